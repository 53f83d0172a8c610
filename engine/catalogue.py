"""Observables as registered parts: one declaration each, from which everything else follows.

An :class:`Observable` declares, in one place, its variables (name, units, long name, the extra
dimensions of one sample), what it needs of the scene (force terms such as ``"bonds"``), how its
samples are laid out in datasets, its sampling class and default, and its ``measure`` function.
A scene kind keeps its observables in a :class:`Catalogue`; the catalogue makes the scene's
``observables`` table (one optional field per observable, :meth:`Catalogue.table_class`), and
the driver, the pipeline's dataset layout and the warm-up read the same declarations.  No
observable's name is written anywhere else.

``measure(model, spec, shared)`` returns ``{variable: array}`` for one sample at the model's
current state; ``spec`` is the scene's sampling of this observable and ``shared`` a dict, one per
sample step, in which observables that need the same sum (the virial of sigma_xy and pressure)
keep it so it is computed once.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Optional

from . import fields as _f
from .sampling import Sampling

#: how an observable's samples are laid out in datasets
SCALAR = "scalar"              # on the main sample dimension (its own, <name>_<main>, if its cadence differs)
PROFILE = "profile"            # on a profile_<main> dimension, with its own coordinate (e.g. y)
PER_PARTICLE = "per_particle"  # on snapshot_<main>, in the per-particle companion file


@dataclass(frozen=True)
class Variable:
    """One recorded variable: ``units`` (reduced units, see the scene's docs), ``long_name``,
    ``dims``, the named extra dimensions of one sample (``("chain",)``, ``("particle",)``), and
    ``symbol``, a short label for figures (matplotlib mathtext; default: the name)."""

    name: str
    units: str
    long_name: str
    dims: tuple = ()
    symbol: str = ""


@dataclass(frozen=True)
class Observable:
    """The declaration of one observable (see the module docs)."""

    name: str
    doc: str
    variables: tuple
    measure: Callable
    sampling: type = Sampling
    default: Optional[Sampling] = None
    needs: tuple = ()
    layout: str = SCALAR
    coords: Optional[Callable] = None   # (model, spec) -> {dim: (values, units, long_name)}
    warm_up: Sampling = field(default_factory=lambda: Sampling(every=0.01))
    additive: bool = False              # added after results were first stored: left out of a scene's dict while off

    def __post_init__(self):
        if self.layout not in (SCALAR, PROFILE, PER_PARTICLE):
            raise ValueError(f"observable {self.name}: unknown layout {self.layout!r}")


#: the most samples one observable may record in one run (beyond it a cadence is surely a typo)
MAX_SAMPLES = 10_000_000


class Table:
    """Base of the generated observables tables: which observables a scene records."""

    catalogue = None

    def check(self, extent, features, error):
        """Refuse samplings that would record nothing useful or far too much, for a run of
        ``extent`` (in the catalogue's unit), raising ``error(field, value, problem, fix)``."""
        unit = self.catalogue.unit
        for name, spec in self.active(features).items():
            where = f"observables.{name}"
            late = [a for a in spec.at if a > extent * (1 + 1e-12)]
            if late:
                raise error(f"{where}.at", list(spec.at), f"{late[0]:g} is past the end of the run ({unit} {extent:g})",
                      f"list {unit}s up to {extent:g}, or lengthen the run")
            if spec.every > extent * (1 + 1e-12) and not spec.at:
                raise error(f"{where}.every", spec.every, f"longer than the whole run ({unit} {extent:g}): only the start "
                      "would be recorded", f"use every <= {extent:g} (e.g. {extent / 100:g}), or at = [...]")
            if spec.every > 0 and extent / spec.every > MAX_SAMPLES:
                raise error(f"{where}.every", spec.every, f"would record {extent / spec.every:.3g} samples "
                      f"(at most {MAX_SAMPLES:.0e})", f"use every >= {extent / MAX_SAMPLES:.3g}")

    def warm_up(self):
        """A table with the observables this one switches on, each at its declaration's warm-up
        cadence (its other settings, e.g. ``kinetic``, kept): what a tiny run needs to compile
        exactly the observable kernels of a scene with this table, and nothing else."""
        specs = {}
        for name, obs in self.catalogue.items.items():
            spec = getattr(self, name)
            specs[name] = None if spec is None else dataclasses.replace(spec, every=obs.warm_up.every,
                                                                         at=obs.warm_up.at)
        return type(self)(**specs)

    def active(self, features):
        """{name: sampling} of the observables switched on whose needs the scene's ``features``
        (the names of its declared force terms) meet, in declaration order."""
        out = {}
        for name, obs in self.catalogue.items.items():
            spec = getattr(self, name)
            if spec is None or not set(obs.needs) <= set(features):
                continue
            out[name] = spec
        return out


class Catalogue:
    """The observables of one scene kind, in declaration order.

    Its scene's ``observables`` table is either made from the declarations
    (:meth:`table_class`, after the last one) or given: ``Catalogue(..., table=Observables)``
    with an :func:`engine.fields.extensible` table defined by the scene module, into which each
    declaration then declares its field -- so the scene module need not import the observables'
    measuring code, and an observable may be declared later (by a test)."""

    def __init__(self, kind, unit, table=None):
        self.kind = kind
        self.unit = unit  # what cadences are measured in ("strain", "time")
        self.items = {}
        self._table = table
        self._bound = table is not None
        if table is not None:
            table.catalogue = self

    def declare(self, obs):
        if obs.name in self.items:
            raise ValueError(f"observable {obs.name!r} of {self.kind} is declared already")
        if self._table is not None and not self._bound:
            raise RuntimeError(f"declare {obs.name!r} before the {self.kind} observables table is made")
        self.items[obs.name] = obs
        if self._bound:
            _f.declare(self._table, _f.Declared(obs.name, Optional[obs.sampling], obs.default, obs.doc,
                                                additive=obs.additive))
        return obs

    def undeclare(self, name):
        """Remove an observable (a test's own, after the test)."""
        self.items.pop(name)
        if self._bound:
            _f.undeclare(self._table, name)

    def __getitem__(self, name):
        return self.items[name]

    def __iter__(self):
        return iter(self.items.values())

    def variable(self, var):
        """(observable, Variable) of variable ``var``."""
        for obs in self.items.values():
            for v in obs.variables:
                if v.name == var:
                    return obs, v
        raise KeyError(var)

    def table_class(self, name, module, doc=""):
        """The frozen dataclass of a scene's observables table: one field per observable, either
        None (off; ``= false`` in TOML) or its sampling, defaulting to the declared default.
        ``module`` is the module that binds the class to ``name``."""
        if self._table is None:
            specs = []
            for obs in self.items.values():
                meta = _f.ADDITIVE if obs.additive else {}
                default = obs.default
                specs.append((obs.name, Optional[obs.sampling],
                              field(default_factory=(lambda d=default: d), metadata=meta)))
            lines = [doc.strip(), "", "Fields (each off, or a sampling in " + self.unit + " units):"]
            lines += [f"    {o.name:18s} {o.doc}" for o in self.items.values()]
            cls = dataclasses.make_dataclass(name, specs, bases=(Table,), frozen=True,
                                             namespace={"catalogue": self, "__doc__": "\n".join(lines)})
            cls.__module__ = module  # the module that binds it to ``name``, so that it pickles
            self._table = cls
        return self._table
