"""The worked example of docs/extending.md, for real: an attractive "sticky" force term between
chain beads and monomers, defined and registered outside ``engine/terms/`` with no line of the
engine or the pipeline edited for it.

It owns everything a term has: two scene fields of ``chains`` (declared here, with their
defaults, checks and docs), a reach beyond contact (so the neighbour list looks farther), its
share of the stability bound, a sweep axis, no LAMMPS form (so cross-checks refuse it by name)
and kernels that follow the registry's signatures.  Tests switch it on with :func:`registered`.

The model.  Between a chain bead and a monomer at distance d, contact distance s = r_i + r_j and
range w (``chains.sticky_range``), with e = ``chains.stickiness`` x k_g [force / length]:

    U(d) = -e/2 (w s)^2 + e w s (d - s)      d < s            (a constant pull, e w s)
    U(d) = -e/2 (s (1 + w) - d)^2            s <= d < s (1 + w)
    U(d) = 0                                 beyond

so the energy and the force are continuous, the force pulls the two together with at most
e w s, and nothing acts beyond (1 + w) s.  The contact term's repulsion (k_g) keeps them apart.
"""

import contextlib
import math
from collections import namedtuple

import numpy as np
from numba import njit

from chainshear.engine.fields import Declared, require
from chainshear.engine.space import displacement
from chainshear.engine.terms.base import BEAD, MONOMER, Term, register, unregister

#: eps [force / length]: e; w [1]: the range as a fraction of s; is_bead (N,) uint8
StickyParams = namedtuple("StickyParams", ["eps", "w", "is_bead"])


@njit(cache=True, nogil=True, inline="always")
def _radial(sp, s, d):
    """(U, dU/dd) of one bead-monomer pair at distance d, contact distance s."""
    e, w = sp.eps, sp.w
    if d < s:
        return -0.5 * e * (w * s) ** 2 + e * w * s * (d - s), e * w * s
    if d < s * (1.0 + w):
        g = s * (1.0 + w) - d
        return -0.5 * e * g * g, e * g
    return 0.0, 0.0


@njit(cache=True, nogil=True, inline="always")
def _pair(sp, fr, p):
    """(i, j, dx, dy, U, F / d) of listed pair ``p``: F / d = 0 for a pair of two beads or two
    monomers, or two coincident disks; F_i = F / d (r_i - r_j) and U = 0 then."""
    i, j = fr.pi[p], fr.pj[p]
    if sp.is_bead[i] == sp.is_bead[j]:
        return i, j, 0.0, 0.0, 0.0, 0.0
    dx, dy = displacement(fr.pos[i, 0], fr.pos[i, 1], fr.pos[j, 0], fr.pos[j, 1], fr.Lx, fr.Ly, fr.offset)
    d = math.sqrt(dx * dx + dy * dy)
    u, du = _radial(sp, fr.pc[p], d)
    return i, j, dx, dy, u, (-du / d if d > 1e-12 else 0.0)


@njit(cache=True, nogil=True)
def forces(sp, fr, force):
    for p in range(fr.npairs):
        i, j, dx, dy, _, f = _pair(sp, fr, p)
        force[i, 0] += f * dx
        force[i, 1] += f * dy
        force[j, 0] -= f * dx
        force[j, 1] -= f * dy
    return 0


@njit(cache=True, nogil=True)
def energy(sp, fr):
    e = 0.0
    for p in range(fr.npairs):
        e += _pair(sp, fr, p)[4]
    return e


@njit(cache=True, nogil=True)
def virial(sp, fr):
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    for p in range(fr.npairs):
        _, _, dx, dy, _, f = _pair(sp, fr, p)
        wxx += dx * f * dx
        wyy += dy * f * dy
        wxy += dx * f * dy
        wyx += dy * f * dx
    return wxx, wyy, wxy, wyx


class Sticky(Term):
    name = "sticky"
    order = 40
    params_class = StickyParams
    forces, energy, virial = forces, energy, virial
    switch = "chains.stickiness"
    axes = {"stickiness": ("chains.stickiness", "1", "bead-monomer attraction e / k_g")}
    example = {"chains.stickiness": 0.05, "chains.sticky_range": 0.25}
    fields = {"chains": (
        Declared("stickiness", float, 0.0,
                 "bead-monomer attraction e / k_g (dimensionless; tests/engine/sticky.py).  Default 0: off.",
                 check=lambda v, ch: require(v >= 0, "stickiness", v, "must be >= 0", "use 0 (off) or e.g. 0.05")),
        Declared("sticky_range", float, 0.2,
                 "range of the attraction beyond contact, as a fraction of r_i + r_j.  Default 0.2.",
                 check=lambda v, ch: require(0 < v <= 1, "sticky_range", v, "must be in (0, 1]", "use e.g. 0.2")),
    )}

    def declared(self, scene):
        return scene.chains.active and scene.chains.stickiness > 0

    def params(self, scene, topology, alarms=True):
        is_bead = np.zeros(topology.n, dtype=np.uint8)
        for start, length in zip(topology.chain_start, topology.chain_len):
            is_bead[start:start + length] = 1
        return StickyParams(float(scene.chains.stickiness * scene.contact_stiffness),
                            float(scene.chains.sticky_range), is_bead)

    def reach(self, scene):
        r_max = max(max(scene.radii), scene.chains.bead_radius)
        return scene.chains.sticky_range * 2.0 * r_max

    def stiffness(self, scene):
        k = scene.numerics.z_contact * scene.chains.stickiness * scene.contact_stiffness
        return {BEAD: k, MONOMER: k}


STICKY = Sticky()


@contextlib.contextmanager
def registered():
    """The sticky term registered (its fields declared) for the duration of the block."""
    register(STICKY)
    try:
        yield STICKY
    finally:
        unregister(STICKY.name)
