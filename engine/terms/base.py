"""The force-term registry and the generic kernels that sum whatever terms a scene declares.

A force term is one module (``engine/terms/<name>.py``) holding, in one place:

* a params namedtuple class (module level, so that numba can cache code that takes it),
* its kernels, small and pure, with one signature each:
      ``forces(p, frame, force) -> int``     add the term's forces into ``force`` (N, 2); return
                                             the number of blow-up alarms it raised (0: none)
      ``energy(p, frame) -> float``          its potential energy [energy]
      ``virial(p, frame) -> (W_xx, W_yy, W_xy, W_yx)``   sum_k r_k,a F_k,b over its interactions,
                                             with relative vectors (minimum image) [energy]
      ``topology(p, frame) -> int``          optional: change the bonded structure in place (break a
                                             bond ...) and return how many changes were made; the
                                             integrator then rebuilds the neighbour list
* a :class:`Term` subclass instance passed to :func:`register`, which says when a scene
  declares the term, builds its params from the scene, and states its share of the stability
  bound.

The integrator, FIRE, the observables and the stability bound only ever see the tuple of the
declared terms' params: :func:`compute_forces` (and friends) loop over it with
``numba.literal_unroll``, and each element dispatches at compile time, by its params class, to
its own term's kernel.  So a scene without a term never compiles or runs any of that term's
code: numba specialises the time loop (``integrate.time_loop``) on the tuple's types.

``Frame`` is what every kernel sees of the configuration: positions (N, 2) [length], radii (N,)
[length], the box Lx, Ly [length] and Lees-Edwards offset [length], the neighbour pairs
``pi[:npairs]``, ``pj[:npairs]`` and their contact distances ``pc[:npairs]`` = r_i + r_j
[length].
"""

import dataclasses
import typing
from collections import namedtuple
from collections.abc import Mapping

import numpy as np
from numba import literal_unroll, njit
from numba.extending import overload

from .. import fields as _fields
from ..scene import Scene

Frame = namedtuple("Frame", ["pos", "rad", "Lx", "Ly", "offset", "pi", "pj", "pc", "npairs"])


def pair_frame(pos, rad, Lx, Ly, offset, pi, pj, npairs=None):
    """A :class:`Frame` for given pairs, their contact distances r_i + r_j computed here (the
    neighbour list writes them itself; this is for pairs from elsewhere, e.g. tests)."""
    pi = np.ascontiguousarray(pi, dtype=np.int32)
    pj = np.ascontiguousarray(pj, dtype=np.int32)
    n = len(pi) if npairs is None else int(npairs)
    pc = rad[pi] + rad[pj]
    return Frame(pos, rad, Lx, Ly, offset, pi, pj, pc, n)


#: particle classes the stability bound distinguishes
MONOMER, BEAD = "monomer", "bead"


class Term:
    """One force term.  Subclasses set the class attributes and override what they need.

    name          registry key, and the name in docs and errors.
    order         position in the force sum (lower first); fixed per term, so the summation
                  order -- and with it every result bit -- does not depend on the scene.
    params_class  the namedtuple class of its kernel parameters.
    forces, energy, virial, topology   its jitted kernels; any may stay None (a term that only
                  changes the topology has no force, energy or virial of its own).
    in_relax      whether FIRE's preparation includes the term (a bond-breaking rule does not:
                  the prepared packing is the same whatever the threshold).
    axes          named sweep axes the term adds to studies: {name: (dotted scene path, units,
                  long_name)}.
    fields        the scene fields the term owns: {table path: (engine.fields.Declared, ...)},
                  e.g. {"chains": (Declared("bending", float, 0.0, doc, check),)}.  Registering
                  the term declares them into that table of the scene (its constructor, study
                  files, dicts and hashes, the docs, the error messages then know them); a field
                  shapes the packing when FIRE includes the term (``in_relax``), unless it says.
    example       scene field values {dotted path: value} that switch the term on in a small
                  chain scene (the generic term tests build their scene from the registry's).
    switch        the scene field that declares the term (for messages), e.g. "chains.bending".
    lammps_refusal  for a term with no faithful LAMMPS form: (problem, fix) of the refusal;
                  a term that neither overrides :meth:`lammps` nor says why is refused too.
    pairwise      whether the term sums over the neighbour pairs ``frame.pi/pj[:npairs]`` and
                  nothing else: the integrator may then call it block by block (a frame of one
                  block's pairs at a time, blocks of disjoint particles on several threads at once; see
                  :mod:`engine.partition`), so its ``forces`` must touch only the particles of
                  the pairs it is given.  The first such term declared (contacts) is; the
                  others are summed after it, whole, on one thread (:func:`split`).
    """

    name = ""
    order = 0
    params_class = None
    forces = energy = virial = topology = None
    in_relax = True
    fields = {}
    example = {}
    axes = {}
    switch = ""
    lammps_refusal = None
    pairwise = False

    def declared(self, scene):
        """Whether ``scene`` declares this term."""
        raise NotImplementedError

    def params(self, scene, topology, alarms=True):
        """The kernel parameters for ``scene`` on a packing with ``topology``
        (:class:`engine.topology.Topology`); ``alarms`` false switches blow-up alarms off."""
        raise NotImplementedError

    def stiffness(self, scene):
        """{particle class: sum of spring constants k_s [force / length] this term attaches to one
        particle of that class}, for the Gershgorin bound omega_max^2 <= 2 sum_s k_s / m (see
        :mod:`engine.stability`).  Terms that only remove stiffness return {}."""
        return {}

    def reach(self, scene):
        """How far beyond contact (r_i + r_j) the term acts between a pair [length]: the
        neighbour list lists every pair closer than r_i + r_j + reach + skin, the largest reach
        of the declared terms.  0 (the default): the term acts only between overlapping
        disks, or not on pairs at all."""
        return 0.0

    def state(self, params):
        """{name: array} of the term's mutable state, carried by checkpoints (default: none)."""
        return {}

    def lammps(self, scene, types):
        """The term in stock LAMMPS styles: {"styles": commands before read_data, "coeffs":
        commands after it, "angles": whether the data file lists angles}; ``types`` is a
        :class:`engine.lammps.Types` (the atom types' radii, the bond types' rest lengths).  None:
        no LAMMPS form, and :func:`engine.lammps.check_expressible` refuses a scene declaring it,
        by the term's name (the default, so that a new term is never silently left out of a
        cross-check)."""
        return None


REGISTRY = {}      # name -> Term, in registration order
_BY_PARAMS = {}    # params class -> Term


class _Axes(Mapping):
    """The sweep axes of the registered terms, {name: (dotted scene path, units, long_name)}: a
    live view, so that a term registered later (a test's) is a study axis too."""

    def _all(self):
        return {name: axis for term in REGISTRY.values() for name, axis in term.axes.items()}

    def __getitem__(self, name):
        return self._all()[name]

    def __iter__(self):
        return iter(self._all())

    def __len__(self):
        return len(self._all())


#: the registered terms' sweep axes (a live view; see :class:`_Axes`)
AXES = _Axes()


def _table(path):
    """The scene's table class at dotted ``path`` ("chains": :class:`engine.scene.Chains`)."""
    cls = Scene
    for part in path.split("."):
        cls = typing.get_type_hints(cls)[part]
    return cls


def _term_fields(term):
    """[(table class, Declared)] of the scene fields ``term`` owns."""
    return [(_table(path), d) for path, decls in term.fields.items() for d in decls]


def register(term):
    """Add a term to the registry (once per name) and declare its scene fields; returns it."""
    if term.name in REGISTRY:
        raise ValueError(f"a force term named {term.name!r} is registered already")
    declared = []
    for table, d in _term_fields(term):
        packing = term.in_relax if d.packing is None else d.packing
        if packing and not term.in_relax:
            raise ValueError(f"{term.name}: field {d.name!r} would shape the packing, but FIRE leaves the term out")
        declared.append((table, dataclasses.replace(d, packing=packing, owner=term.name)))
    for table, d in declared:
        _fields.declare(table, d)
    REGISTRY[term.name] = term
    _BY_PARAMS[term.params_class] = term
    return term


def unregister(name):
    """Remove a term from the registry, and its scene fields (a test's own term, after the
    test); returns it."""
    term = REGISTRY.pop(name)
    _BY_PARAMS.pop(term.params_class, None)
    for table, d in _term_fields(term):
        _fields.undeclare(table, d.name)
    return term


def declared(scene, relax=False):
    """The terms ``scene`` declares, in summation order (``relax``: those FIRE uses)."""
    # a term FIRE leaves out is not asked (its fields are not the preparation's: see fields.PACKING)
    out = [t for t in REGISTRY.values() if (t.in_relax or not relax) and t.declared(scene)]
    return sorted(out, key=lambda t: t.order)


def reach(scene, relax=False):
    """The largest :meth:`Term.reach` of the terms ``scene`` declares (``relax``: those FIRE
    uses) [length]: how far beyond contact the neighbour list must look."""
    return max([float(t.reach(scene)) for t in declared(scene, relax)], default=0.0)


def assemble(scene, topology, alarms=True, relax=False):
    """(terms, params tuple) of what ``scene`` declares, ready for the kernels."""
    terms = declared(scene, relax)
    return terms, tuple(t.params(scene, topology, alarms) for t in terms)


def split(terms, params):
    """(the threaded pair term's params, the other terms' params tuple).  The first declared
    term with :attr:`Term.pairwise` (contacts, which every scene declares) is summed block by
    block, on threads; any other term, pairwise or not, whole, after it, in summation order.
    One term only: numba's parallel loops cannot take a tuple of namedtuples (numba issues
    9098 and 10139), and one namedtuple they can."""
    first = next((k for k, t in enumerate(terms) if t.pairwise), None)
    if first is None:
        raise ValueError("no pairwise force term declared: every scene declares contacts")
    return params[first], tuple(p for k, p in enumerate(params) if k != first)


# -- dispatch: each params class to its own term's kernel, at compile time ---------------------


def _term_of(p):
    cls = getattr(p, "instance_class", None)
    if cls not in _BY_PARAMS:
        raise TypeError(f"{p} is not the params of a registered force term")
    return _BY_PARAMS[cls]


def term_forces(p, frame, force):
    raise NotImplementedError("jitted code only")


def term_energy(p, frame):
    raise NotImplementedError("jitted code only")


def term_virial(p, frame):
    raise NotImplementedError("jitted code only")


def term_topology(p, frame):
    raise NotImplementedError("jitted code only")


_JIT = {"cache": True, "nogil": True}


@overload(term_forces, jit_options=_JIT)
def _forces(p, frame, force):
    fn = _term_of(p).forces
    if fn is None:  # a term with no force of its own (a rule such as bond breaking)
        return lambda p, frame, force: 0
    return lambda p, frame, force: fn(p, frame, force)


@overload(term_energy, jit_options=_JIT)
def _energy(p, frame):
    fn = _term_of(p).energy
    if fn is None:
        return lambda p, frame: 0.0
    return lambda p, frame: fn(p, frame)


@overload(term_virial, jit_options=_JIT)
def _virial(p, frame):
    fn = _term_of(p).virial
    if fn is None:
        return lambda p, frame: (0.0, 0.0, 0.0, 0.0)
    return lambda p, frame: fn(p, frame)


@overload(term_topology, jit_options=_JIT)
def _topology(p, frame):
    fn = _term_of(p).topology
    if fn is None:
        return lambda p, frame: 0
    return lambda p, frame: fn(p, frame)


# -- the sums over a scene's terms --------------------------------------------------------------


def add_forces(params, frame, force):
    """Add the forces of the terms of the params tuple ``params`` (which may be empty) to
    ``force``, not zeroed first; returns the alarms raised.  Jitted code only."""
    raise NotImplementedError("jitted code only")


@overload(add_forces, jit_options=_JIT)
def _add_forces(params, frame, force):
    if len(params) == 0:  # literal_unroll cannot iterate an empty tuple
        return lambda params, frame, force: 0

    def impl(params, frame, force):
        alarms = 0
        for p in literal_unroll(params):
            alarms += term_forces(p, frame, force)
        return alarms
    return impl


@njit(cache=True, nogil=True)
def compute_forces(params, frame, force):
    """Zero ``force`` and add every term's forces (``params``: the declared terms' params
    tuple, :func:`add_forces`); returns the number of alarms raised."""
    force[:, :] = 0.0
    return add_forces(params, frame, force)


@njit(cache=True, nogil=True)
def potential_energy(params, frame):
    """Total potential energy of the terms whose params tuple is ``params`` [energy]."""
    e = 0.0
    for p in literal_unroll(params):
        e += term_energy(p, frame)
    return e


@njit(cache=True, nogil=True)
def virial(params, frame):
    """(W_xx, W_yy, W_xy, W_yx) summed over the terms of the params tuple ``params`` [energy]."""
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    for p in literal_unroll(params):
        a, b, c, d = term_virial(p, frame)
        wxx += a
        wyy += b
        wxy += c
        wyx += d
    return wxx, wyy, wxy, wyx


@njit(cache=True, nogil=True)
def update_topology(params, frame):
    """Let the terms that change the bonded structure do so; returns the number of changes."""
    changes = 0
    for p in literal_unroll(params):
        changes += term_topology(p, frame)
    return changes
