"""Claims as data: a study states what it expects, and each claim is decided from its seeds.

A study file may hold ``[[claim]]`` tables.  Each names a quantity of a recorded variable
(:mod:`pipeline.quantities`: peak, plateau, crossing, rise exponent, ...), where in the sweep
to take it, and a relation::

    [[claim]]
    id = "overshoot_grows"                 # letters, digits, _ . + -; unique in the study
    paper = "the overshoot grows with chain length"   # the paper's words
    source = "Fig. 1a, p. 2"               # where they come from
    quantity = "peak"                      # with its parameters: window, level, at, distance
    variable = "sigma_xy"
    window = [0.0, 3.0]
    relation = "greater"                   # greater | less | equal | ratio | monotone | argmax
    of = { chain_length = 64 }             # the selection the claim is about
    than = { chain_length = 0 }            # what it is compared with (or a number)

``of``, ``than`` and ``baseline`` are selections: a value for each sweep dimension (the seed
excepted).  ``than`` and ``baseline`` take every coordinate of ``of`` they do not set, so
``than = { chain_length = 0 }`` is "the same point without a chain".  Each may also set the
quantity's keys (``quantity``, ``variable``, ``window``, ...) for its own side, so a peak can
be compared with a plateau.  A list in ``of`` (``chain_length = [32, 64]``) makes one atomic
claim per value, with ids ``overshoot_grows[chain_length=32]``, ...

Relations (A: the quantity at ``of``; B: at ``than``; minus ``baseline`` on both sides if given)::

    greater     A - B > margin (default 0)
    less        A - B < -margin
    equal       |A - B| <= tolerance
    ratio       |A / B - value| <= tolerance
    monotone    along = an axis, direction = "increasing" | "decreasing": every neighbouring
                pair along the axis, decided as greater (increasing) or less
    argmax      along = an axis, maximum_at = one of its values: the value there greater than
                at every other value of the axis

The decision (:func:`decide`, written once here and in the docs' guide to claims).  Every
selection is a set of seeds: its mean and standard error (n - 1 standard deviation over
sqrt(n)).  Two selections whose tasks share their packings seed by seed (a rate or a
stiffness changes nothing of the packing) are paired: the covariance of their means enters;
otherwise they are independent.  The claim's figure f (A - B, or A / B) gets its standard
error s by propagating those of the means (exact for a difference, first order for a ratio).
At confidence z (default 2 standard errors)::

    greater, less   supported if (f - bound) > z s on the claim's side, contradicted if it is
                    beyond z s on the other side, else unresolved
    equal, ratio    an equivalence test: the interval f +- z s inside the tolerance band:
                    supported; wholly outside it: contradicted; else unresolved
    monotone,       every pair decided by greater / less: all supported: supported; any
    argmax          contradicted: contradicted; else unresolved

A standard error needs two seeds: with one seed a claim is unresolved, unless the scene kind
draws no random number (the pulled chain), where one run is exact.  A seed without a value (a
failed task, a level never crossed) leaves the claim unresolved and says so; it is not
dropped, because a failure may depend on the physics.  Seeds that never ran (an accuracy
study's unneeded ones) are not part of any selection.
"""

import dataclasses
import difflib
import itertools
import math
import re

import numpy as np

from . import quantities as qty
from .checks import fail as _fail
from .checks import is_number as _is_number
from .checks import on_axis as _on_axis
from .states import TaskState

SUPPORTED, CONTRADICTED, UNRESOLVED = "supported", "contradicted", "unresolved"
#: why a claim on one seed is unresolved: the one reason more seeds can mend
ONE_SEED = "one seed: a standard error needs two"
#: the confidence, in standard errors, a claim is decided at unless it states its own
CONFIDENCE = 2.0
RELATIONS = ("greater", "less", "equal", "ratio", "monotone", "argmax")
QUANTITY_KEYS = ("quantity", "variable") + qty.PARAMETERS
CLAIM_KEYS = ("id", "paper", "source", "note", "relation", "of", "than", "baseline", "along", "direction",
              "maximum_at", "tolerance", "value", "margin", "confidence") + QUANTITY_KEYS
ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,79}$")
#: the rule in words, for datasets' attributes and the report
RULE = (f"mean and standard error over seeds, paired by seed where the selections share their packings; "
        f"greater / less: supported if the difference is beyond z standard errors on the claim's side, "
        f"contradicted if beyond z on the other; equal / ratio: the interval +- z standard errors inside "
        f"the tolerance: supported, wholly outside: contradicted; monotone / argmax: every pair so; "
        f"z = {CONFIDENCE:g} unless a claim states its confidence (pipeline/claims.py)")


@dataclasses.dataclass(frozen=True)
class Side:
    """A quantity at one selection of the sweep."""

    select: tuple            # ((dimension, value), ...) in the study's dimension order
    quantity: str
    variable: str
    params: tuple            # ((parameter, value), ...)

    @property
    def coords(self):
        return dict(self.select)

    @property
    def label(self):
        return ", ".join(f"{d}={_fmt_value(v)}" for d, v in self.select) or "the base scene"

    @property
    def measurement(self):
        """What is measured, independent of where: the key of a cache of measurements."""
        return (self.quantity, self.variable, self.params)


@dataclasses.dataclass(frozen=True)
class Claim:
    id: str
    paper: str
    source: str
    relation: str
    of: Side
    than: object = None      # a Side, a number, or None (monotone, argmax)
    baseline: Side = None
    along: str = None
    direction: str = None
    maximum_at: object = None
    along_values: tuple = ()
    tolerance: float = None
    value: float = None
    margin: float = 0.0
    confidence: float = CONFIDENCE
    note: str = ""
    units: str = "1"

    @property
    def sides(self):
        """Every selection the claim reads (monotone and argmax: one per value of the axis)."""
        if self.along is not None:
            return [self._at(v) for v in self.along_values] + ([self.baseline] if self.baseline else [])
        return [s for s in (self.of, self.than, self.baseline) if isinstance(s, Side)]

    def _at(self, v):
        sel = tuple((d, v if d == self.along else x) for d, x in self.of.select)
        return dataclasses.replace(self.of, select=sel)

    @property
    def statement(self):
        """The relation in words, e.g. 'peak of sigma_xy at chain_length=64 > at chain_length=0'."""
        q = f"{self.of.quantity} of {self.of.variable}"
        if self.along is not None:
            what = (f"{self.direction} along {self.along}" if self.relation == "monotone"
                    else f"largest at {self.along}={_fmt_value(self.maximum_at)}")
            pinned = ", ".join(f"{d}={_fmt_value(v)}" for d, v in self.of.select if d != self.along)
            return f"{q} {what}" + (f" ({pinned})" if pinned else "")
        other = _fmt_value(self.than) if not isinstance(self.than, Side) else (
            self.than.label if self.than.measurement == self.of.measurement
            else f"{self.than.quantity} of {self.than.variable} at {self.than.label}")
        rel = {"greater": ">", "less": "<", "equal": "=", "ratio": "/"}[self.relation]
        if self.relation in ("greater", "less"):
            tail = f" {'+' if self.relation == 'greater' else '-'} {self.margin:g}" if self.margin else ""
        elif self.relation == "equal":
            tail = f" within {self.tolerance:g}"
        else:
            tail = f" = {self.value:g} within {self.tolerance:g}"
        base = f" (each minus {self.baseline.quantity} at {self.baseline.label})" if self.baseline else ""
        return f"{q} at {self.of.label} {rel} {other}{tail}{base}"


def _fmt_value(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


# --- validation ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Context:
    """What a study's claims are checked against."""

    where: str
    dims: tuple              # ((name, values), ...) of the study, seed included
    variables: dict          # {name: (layout, units)} every task records
    sample_units: str
    extents: tuple           # ((task coords, end of its sample coordinate), ...)

    def extent(self, coords):
        """The end of the runs at a selection: the smallest over its tasks."""
        ends = [e for c, e in self.extents if all(c.get(d) == v for d, v in coords.items())]
        return min(ends or [e for _, e in self.extents])


def parse(raw, ctx):
    """The validated claims of a study's ``[[claim]]`` list (atomic: lists in ``of`` expanded)."""
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list):
        _fail(ctx.where, "claim", raw, "must be a list of tables", "write [[claim]] followed by its keys")
    out, seen = [], set()
    for k, spec in enumerate(raw):
        for c in _claim(ctx, f"claim[{k}]", spec):
            if c.id in seen:
                _fail(ctx.where, f"claim[{k}].id", c.id, "another claim of this study has that id",
                      "give every claim its own id")
            seen.add(c.id)
            out.append(c)
    return tuple(out)


def _check_keys(ctx, at, spec, allowed):
    if not isinstance(spec, dict):
        _fail(ctx.where, at, spec, "must be a table", "write it as { key = value, ... }")
    for key in spec:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.5)
            _fail(ctx.where, f"{at}.{key}", spec[key], "unknown key",
                  f"did you mean '{close[0]}'?" if close else f"valid keys are {', '.join(allowed)}")


def _text(ctx, at, spec, key, required=True):
    v = spec.get(key, None if required else "")
    if not isinstance(v, str) or (required and not v.strip()):
        _fail(ctx.where, f"{at}.{key}", v, "missing" if v is None else "expected a non-empty string",
              {"id": 'write id = "overshoot_grows"', "paper": "quote the paper's words, e.g. paper = \"the overshoot "
               "grows with chain length\"", "source": 'say where, e.g. source = "Fig. 1a, p. 2"'}.get(key, "write a string"))
    return v


def _claim(ctx, at, spec):
    _check_keys(ctx, at, spec, CLAIM_KEYS)
    cid = _text(ctx, at, spec, "id")
    if not ID.match(cid):
        _fail(ctx.where, f"{at}.id", cid, "not a plain name", "use letters, digits, _ . + - (it names the claim in "
              "the dataset and the report)")
    rel = spec.get("relation")
    if rel not in RELATIONS:
        close = difflib.get_close_matches(str(rel), RELATIONS, n=1, cutoff=0.4)
        _fail(ctx.where, f"{at}.relation", rel, "unknown relation" if rel is not None else "missing",
              f"did you mean '{close[0]}'?" if close and rel is not None else f"use one of {', '.join(RELATIONS)}")
    common = dict(id=cid, paper=_text(ctx, at, spec, "paper"), source=_text(ctx, at, spec, "source"),
                  note=_text(ctx, at, spec, "note", required=False), relation=rel,
                  confidence=_positive(ctx, at, spec, "confidence", CONFIDENCE))
    defaults = {k: spec[k] for k in QUANTITY_KEYS if k in spec}
    if rel in ("monotone", "argmax"):
        return [_along_claim(ctx, at, spec, defaults, common)]
    return _pair_claims(ctx, at, spec, defaults, common)


def _positive(ctx, at, spec, key, default, required=False):
    v = spec.get(key, default)
    if v is None and required:
        _fail(ctx.where, f"{at}.{key}", None, f"a '{spec.get('relation')}' claim needs it", f"add {key} = 0.1 "
              "(in the units of the quantity)" if key == "tolerance" else f"add {key} = 1.0")
    if v is not None and not (_is_number(v) and v > 0 if key != "margin" else _is_number(v) and v >= 0):
        _fail(ctx.where, f"{at}.{key}", v, "expected a positive number" if key != "margin" else
              "expected a number >= 0", f"e.g. {key} = {2.0 if key == 'confidence' else 0.1}")
    return None if v is None else float(v)


def _forbid(ctx, at, spec, keys, rel):
    for key in keys:
        if key in spec:
            _fail(ctx.where, f"{at}.{key}", spec[key], f"a '{rel}' claim takes no {key}", f"remove {key}")


def _pair_claims(ctx, at, spec, defaults, common):
    rel = common["relation"]
    _forbid(ctx, at, spec, ("along", "direction", "maximum_at"), rel)
    if rel in ("greater", "less"):
        _forbid(ctx, at, spec, ("tolerance", "value"), rel)
    else:
        _forbid(ctx, at, spec, ("margin",) + (("value",) if rel == "equal" else ()), rel)
    tol = _positive(ctx, at, spec, "tolerance", None, required=rel in ("equal", "ratio"))
    value = spec.get("value")
    if rel == "ratio" and not (_is_number(value) and value != 0):
        _fail(ctx.where, f"{at}.value", value, "a ratio claim needs the ratio it expects (a non-zero number)",
              "add value = 2.0")
    margin = _positive(ctx, at, spec, "margin", 0.0)
    of = spec.get("of", {})
    _check_keys(ctx, f"{at}.of", of, _selection_keys(ctx))
    if "than" not in spec:
        _fail(ctx.where, f"{at}.than", None, f"a '{rel}' claim compares two things", "add than = { chain_length = 0 } "
              "(a selection) or than = 2.0 (a number)")
    listed = [d for d, v in of.items() if isinstance(v, list) and d not in QUANTITY_KEYS]
    if len(listed) > 1:
        _fail(ctx.where, f"{at}.of", of, "more than one list", f"list one dimension ({listed[0]}) and write "
              "another claim for the other")
    values = of[listed[0]] if listed else [None]
    if listed and not values:
        _fail(ctx.where, f"{at}.of.{listed[0]}", [], "an empty list", "list at least one value")
    out = []
    for v in values:
        one = dict(of, **({listed[0]: v} if listed else {}))
        cid = common["id"] + (f"[{listed[0]}={_fmt_value(v)}]" if listed else "")
        a = _side(ctx, f"{at}.of", one, defaults, None)
        than = spec["than"]
        b = float(than) if _is_number(than) else _side(ctx, f"{at}.than", than, defaults, a)
        base = _side(ctx, f"{at}.baseline", spec["baseline"], defaults, a) if "baseline" in spec else None
        _check_comparable(ctx, at, a, b if rel != "ratio" else None, base)
        out.append(Claim(**dict(common, id=cid), of=a, than=b, baseline=base, tolerance=tol,
                         value=None if value is None else float(value), margin=margin, units=_units(ctx, a)))
    return out


def _along_claim(ctx, at, spec, defaults, common):
    rel = common["relation"]
    _forbid(ctx, at, spec, ("than", "tolerance", "value") + (("maximum_at",) if rel == "monotone" else ("direction",)),
            rel)
    along = spec.get("along")
    dims = dict(ctx.dims)
    if along not in dims or along == "seed" or len(dims[along]) < 2:
        ok = [d for d, v in ctx.dims if d != "seed" and len(v) > 1]
        _fail(ctx.where, f"{at}.along", along, "not a dimension of this study with two or more values",
              f"use one of {', '.join(ok)}" if ok else "a monotone or argmax claim needs a sweep axis")
    if rel == "monotone" and spec.get("direction") not in ("increasing", "decreasing"):
        _fail(ctx.where, f"{at}.direction", spec.get("direction"), "expected 'increasing' or 'decreasing'",
              'write direction = "increasing"')
    best = None
    if rel == "argmax":
        best = _on_axis(spec.get("maximum_at"), dims[along])
        if best is None:
            _fail(ctx.where, f"{at}.maximum_at", spec.get("maximum_at"), f"not a value of {along}",
                  f"use one of {', '.join(map(_fmt_value, dims[along]))}")
    of = dict(spec.get("of", {}))
    _check_keys(ctx, f"{at}.of", of, _selection_keys(ctx))
    if along in of:
        _fail(ctx.where, f"{at}.of.{along}", of[along], f"the claim runs along {along}", f"remove {along} from of")
    of[along] = dims[along][0]
    a = _side(ctx, f"{at}.of", of, defaults, None)
    base = _side(ctx, f"{at}.baseline", spec["baseline"], defaults, a) if "baseline" in spec else None
    _check_comparable(ctx, at, a, a, base)
    return Claim(**common, of=a, baseline=base, along=along, direction=spec.get("direction"), maximum_at=best,
                 along_values=tuple(dims[along]), margin=_positive(ctx, at, spec, "margin", 0.0), units=_units(ctx, a))


def _selection_keys(ctx):
    return tuple(d for d, _ in ctx.dims if d != "seed") + QUANTITY_KEYS


def _side(ctx, at, spec, defaults, parent):
    """A :class:`Side` from a selection table, its quantity keys over the claim's ``defaults``, its
    coordinates over ``parent``'s (the ``of`` side, for ``than`` and ``baseline``)."""
    _check_keys(ctx, at, spec, _selection_keys(ctx))
    keys = dict(defaults, **{k: v for k, v in spec.items() if k in QUANTITY_KEYS})
    coords = dict(parent.select) if parent is not None else {}
    for d, values in ctx.dims:
        if d in spec:
            v = _on_axis(spec[d], values)
            if v is None:
                _fail(ctx.where, f"{at}.{d}", spec[d], f"not a value of {d}",
                      f"use one of {', '.join(map(_fmt_value, values))}")
            coords[d] = v
        elif d != "seed" and len(values) == 1:
            coords[d] = values[0]
    missing = [d for d, _ in ctx.dims if d != "seed" and d not in coords]
    if missing:
        _fail(ctx.where, at, spec, f"leaves {', '.join(missing)} open (a claim compares single sweep points)",
              f"add {missing[0]} = one of {', '.join(map(_fmt_value, dict(ctx.dims)[missing[0]]))}")
    q, var, params = _measurement(ctx, at, keys, ctx.extent(coords))
    return Side(select=tuple((d, coords[d]) for d, _ in ctx.dims if d in coords), quantity=q, variable=var,
                params=params)


def _measurement(ctx, at, keys, extent):
    q = keys.get("quantity")
    if q not in qty.QUANTITIES:
        close = difflib.get_close_matches(str(q), list(qty.QUANTITIES), n=1, cutoff=0.4)
        _fail(ctx.where, f"{at}.quantity", q, "unknown quantity" if q is not None else "missing",
              f"did you mean '{close[0]}'?" if close and q is not None else f"use one of {', '.join(qty.QUANTITIES)}")
    spec = qty.QUANTITIES[q]
    var = keys.get("variable", "y" if spec.layout == "per_particle" else None)
    if var not in ctx.variables:
        close = difflib.get_close_matches(str(var), sorted(ctx.variables), n=1, cutoff=0.5)
        _fail(ctx.where, f"{at}.variable", var, "no task of this study records that variable" if var is not None
              else "missing", f"did you mean '{close[0]}'?" if close else
              f"use one of {', '.join(sorted(ctx.variables))}, or switch its observable on in [scene.observables]")
    layout = ctx.variables[var][0]
    if layout != spec.layout:
        fits = sorted(v for v, (lay, _) in ctx.variables.items() if lay == spec.layout)
        _fail(ctx.where, f"{at}.variable", var, f"a {layout} variable; '{q}' reads a {spec.layout} one",
              f"use {', '.join(fits)}" if fits else f"choose a quantity of a {layout} variable")
    params = {}
    for key in qty.PARAMETERS:
        if key in keys and key not in spec.needs + spec.optional:
            _fail(ctx.where, f"{at}.{key}", keys[key], f"a '{q}' quantity takes no {key}", f"remove {key}")
        if key in spec.needs and key not in keys:
            _fail(ctx.where, f"{at}.{key}", None, f"a '{q}' quantity needs it", {
                "window": "add window = [2.0, 3.0] (of the sample coordinate)", "level": "add level = 0.5",
                "at": "add at = 1.0 (a sample coordinate)", "distance": "add distance = 6.0 (length)"}[key])
        if key in keys:
            params[key] = _param(ctx, f"{at}.{key}", key, keys[key], extent)
    return q, var, tuple(sorted(params.items()))


def _param(ctx, at, key, v, extent):
    if key == "window":
        if not (isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v) and v[0] < v[1]):
            _fail(ctx.where, at, v, "expected two numbers [low, high] with low < high", "write window = [2.0, 3.0]")
        if v[0] >= extent:
            _fail(ctx.where, at, v, f"starts after the end of the runs there ({extent:g})",
                  f"use a window inside [0, {extent:g}]")
        return (float(v[0]), float(v[1]))
    if not _is_number(v) or (key == "distance" and v <= 0):
        _fail(ctx.where, at, v, "expected a positive number" if key == "distance" else "expected a finite number",
              f"write {key} = 1.0")
    if key == "at" and not 0 <= v <= extent:
        _fail(ctx.where, at, v, f"outside the runs there (0 to {extent:g})", f"use a sample inside [0, {extent:g}]")
    return float(v)


def _units(ctx, side):
    return qty.units_of(side.quantity, ctx.variables[side.variable][1], ctx.sample_units)


def _check_comparable(ctx, at, a, b, base):
    """Sides of a difference must share units; a ratio may divide any two quantities."""
    if base is not None and _units(ctx, base) != _units(ctx, a):
        _fail(ctx.where, f"{at}.baseline", base.quantity, f"in {_units(ctx, base)}, the claim in {_units(ctx, a)}",
              "subtract a quantity in the same units")
    if isinstance(b, Side) and _units(ctx, b) != _units(ctx, a):
        _fail(ctx.where, f"{at}.than", b.quantity, f"in {_units(ctx, b)}, of in {_units(ctx, a)}",
              "compare quantities in the same units (a ratio of two different quantities: relation = \"ratio\")")


# --- decision -----------------------------------------------------------------------------


@dataclasses.dataclass
class Sample:
    """A selection's values, one per seed (NaN: a seed without a value)."""

    seeds: np.ndarray
    values: np.ndarray
    packings: tuple = None    # each seed's packing identity, where the dataset records it
    exact: bool = False       # a deterministic kind: a single run is the value, without error

    @property
    def n(self):
        return int(self.values.size)

    @property
    def mean(self):
        return float(np.mean(self.values)) if self.n else float("nan")

    @property
    def error(self):
        if self.exact:
            return 0.0
        return float(np.std(self.values, ddof=1) / math.sqrt(self.n)) if self.n > 1 else float("inf")

    def describe(self, digits=3):
        if not self.n:
            return "not run"
        e = self.error
        err = "" if self.exact else f" ± {e:.2g}" if math.isfinite(e) else " (one seed)"
        return f"{self.mean:.{digits}g}{err}" + ("" if self.exact else f" (n={self.n})")


@dataclasses.dataclass
class Test:
    """One decided comparison: the estimate of the claim's figure, its error and the verdict."""

    state: str
    estimate: float
    error: float
    figure: str               # the test's figure in words
    seeds_factor: float       # (z error / distance to the decision), for the rounds; 0 when decided
    paired: bool = False


@dataclasses.dataclass
class Verdict:
    claim: Claim
    state: str
    tests: list               # the Tests (one; monotone and argmax: one per pair)
    samples: list             # the Samples of claim.sides, in order
    reason: str = ""          # why it is unresolved, when it is not the seeds' spread

    @property
    def n_seeds(self):
        return min([s.n for s in self.samples] or [0])

    @property
    def seeds_factor(self):
        """How far the seeds are from deciding it: about (z error / margin)^2 is the factor of seeds
        more it needs (:func:`pipeline.adaptive.next_count`); 0 when decided, inf when unknown."""
        if self.state != UNRESOLVED:
            return 0.0
        if self.reason:
            return math.inf if self.reason == ONE_SEED else 0.0
        return max([t.seeds_factor for t in self.tests if t.state == UNRESOLVED] or [0.0])

    @property
    def figure(self):
        if len(self.tests) == 1:
            return self.tests[0].figure
        worst = [t for t in self.tests if t.state != SUPPORTED] or self.tests
        return "; ".join(t.figure for t in worst)

    @property
    def ours(self):
        c = self.claim
        if c.along is not None:
            return f"{c.along} " + ", ".join(f"{_fmt_value(v)}: {s.describe()}" for v, s in zip(c.along_values, self.samples))
        parts = [f"{c.of.label}: {self.samples[0].describe()}"]
        if isinstance(c.than, Side):
            parts.append(f"{c.than.label}: {self.samples[1].describe()}")
        if c.baseline is not None:
            parts.append(f"baseline {c.baseline.label}: {self.samples[-1].describe()}")
        return "; ".join(parts)


def _paired(a, b):
    """Whether two selections share their packings seed by seed (at least two seeds in common)."""
    if a.exact or b.exact or a.packings is None or b.packings is None:
        return False
    ib = {s: k for k, s in enumerate(b.seeds)}
    common = [(k, ib[s]) for k, s in enumerate(a.seeds) if s in ib]
    return len(common) >= 2 and all(a.packings[i] == b.packings[j] for i, j in common)


def _covariance(a, b):
    """The covariance of two selections' means: their seeds' covariance over the seeds they share,
    where those seeds ran on the same packings (paired); 0 otherwise (independent)."""
    if not _paired(a, b):
        return 0.0
    ib = {s: k for k, s in enumerate(b.seeds)}
    common = [(k, ib[s]) for k, s in enumerate(a.seeds) if s in ib]
    x = np.array([a.values[i] for i, _ in common])
    y = np.array([b.values[j] for _, j in common])
    return float(np.cov(x, y, ddof=1)[0, 1]) * len(common) / (a.n * b.n)


def _propagate(samples, grad):
    """Standard error of a function of the selections' means with gradient ``grad`` (first order).
    Selections paired on the very same seeds are combined seed by seed first (the standard error
    of the per-seed combination: exact for a paired difference, free of round-off when the
    common part is large); what remains adds through the covariances of the means."""
    used = [i for i, g in enumerate(grad) if g]
    clusters = []
    for i in used:
        for c in clusters:
            j = c[0]
            if list(samples[i].seeds) == list(samples[j].seeds) and _paired(samples[i], samples[j]):
                c.append(i)
                break
        else:
            clusters.append([i])
    var = 0.0
    for c in clusters:
        if len(c) == 1:
            var += grad[c[0]] ** 2 * samples[c[0]].error ** 2
        else:
            y = sum(grad[i] * samples[i].values for i in c)
            var += float(np.var(y, ddof=1)) / y.size
    for a, b in itertools.combinations(range(len(clusters)), 2):
        for i in clusters[a]:
            for j in clusters[b]:
                var += 2 * grad[i] * grad[j] * _covariance(samples[i], samples[j])
    return math.sqrt(max(var, 0.0))


def _one_sided(f, s, bound, sign, z, paired, unit):
    """greater (sign +1): f > bound; less (sign -1): f < bound."""
    t = sign * (f - bound)
    state = SUPPORTED if t > z * s else CONTRADICTED if t < -z * s else UNRESOLVED
    figure = f"Δ = {f:+.3g} ± {s:.2g}{unit}" + (f" against {bound:+.3g}" if bound else "") + \
             (f", {(f - bound) / s:+.1f} SE" if s > 0 else "") + (", paired" if paired else "")
    factor = 0.0 if state != UNRESOLVED else (z * s / abs(t) if t else math.inf)
    return Test(state, f, s, figure, factor, paired)


def _equivalence(f, s, lo, hi, z, paired, what, unit):
    """The interval f +- z s against the band [lo, hi]."""
    a, b = f - z * s, f + z * s
    state = SUPPORTED if lo <= a and b <= hi else CONTRADICTED if a > hi or b < lo else UNRESOLVED
    d = 4 if what == "ratio" else 3
    figure = f"{what} = {f:.{d}g}, [{a:.{d}g}, {b:.{d}g}] at {z:g} SE against [{lo:.{d}g}, {hi:.{d}g}]{unit}" + \
             (", paired" if paired else "")
    if state != UNRESOLVED:
        return Test(state, f, s, figure, 0.0, paired)
    m = min(f - lo, hi - f) if lo < f < hi else max(f - hi, lo - f)
    return Test(state, f, s, figure, z * s / m if m > 0 else math.inf, paired)


def _test(claim, a, b, base):
    """The Test of A against B (a Sample or a number), each minus ``base`` (a Sample) if given."""
    z, samples = claim.confidence, [a] + ([b] if isinstance(b, Sample) else []) + ([base] if base else [])
    ib, ic = (1 if isinstance(b, Sample) else None), (len(samples) - 1 if base else None)
    mean = [x.mean for x in samples]
    A = mean[0] - (mean[ic] if base else 0.0)
    B = (mean[ib] - (mean[ic] if base else 0.0)) if ib is not None else float(b)
    paired = ib is not None and _paired(a, samples[ib])
    unit = "" if claim.units == "1" else f" {claim.units}"
    if claim.relation == "ratio":
        g = [0.0] * len(samples)
        g[0] = 1.0 / B
        if ib is not None:
            g[ib] = -A / B ** 2
        if base:
            g[ic] = (A - B) / B ** 2 if ib is not None else -1.0 / B
        s = _propagate(samples, g)
        return _equivalence(A / B, s, claim.value - claim.tolerance, claim.value + claim.tolerance, z, paired,
                            "ratio", "")
    g = [0.0] * len(samples)
    g[0] = 1.0
    if ib is not None:
        g[ib] = -1.0
    elif base:
        g[ic] = -1.0  # a constant is compared with the excess A - baseline
    s = _propagate(samples, g)
    f = A - B
    if claim.relation == "equal":
        return _equivalence(f, s, -claim.tolerance, claim.tolerance, z, paired, "Δ", unit)
    sign = 1.0 if claim.relation == "greater" else -1.0
    return _one_sided(f, s, sign * claim.margin, sign, z, paired, unit)


def _why_not(samples, exact):
    """A reason no decision can be made from these samples, or ''."""
    for s in samples:
        if not s.n:
            return "not run (no seed of a selection is in the dataset)"
    bad = [(s, int(np.sum(~np.isfinite(s.values)))) for s in samples]
    bad = [(s, k) for s, k in bad if k]
    if bad:
        return f"{sum(k for _, k in bad)} seed(s) have no value (a failed or missing task, or a quantity that does " \
               "not exist there, such as a level never crossed)"
    if not exact and min(s.n for s in samples) < 2:
        return ONE_SEED
    return ""


def decide(claim, samples):
    """The :class:`Verdict` of ``claim`` from the Samples of its ``sides`` (in that order)."""
    exact = all(s.exact for s in samples)
    why = _why_not(samples, exact)
    if why:
        return Verdict(claim, UNRESOLVED, [], samples, why)
    base = samples[-1] if claim.baseline is not None else None
    if claim.along is None:
        b = samples[1] if isinstance(claim.than, Side) else claim.than
        tests = [_test(claim, samples[0], b, base)]
    else:
        vals = samples[:len(claim.along_values)]
        if claim.relation == "monotone":
            up = claim.direction == "increasing"
            rel = dataclasses.replace(claim, relation="greater" if up else "less")
            pairs = list(zip(vals[1:], vals[:-1]))
        else:
            rel = dataclasses.replace(claim, relation="greater")
            k = claim.along_values.index(claim.maximum_at)
            pairs = [(vals[k], v) for j, v in enumerate(vals) if j != k]
        tests = [_test(rel, a, b, base) for a, b in pairs]
        labels = _pair_labels(claim)
        for t, lab in zip(tests, labels):
            t.figure = f"{lab}: {t.figure}"
    states = {t.state for t in tests}
    state = CONTRADICTED if CONTRADICTED in states else SUPPORTED if states == {SUPPORTED} else UNRESOLVED
    return Verdict(claim, state, tests, samples)


def _pair_labels(claim):
    v = [_fmt_value(x) for x in claim.along_values]
    if claim.relation == "monotone":
        return [f"{a}→{b}" for a, b in zip(v[:-1], v[1:])]
    best = _fmt_value(claim.maximum_at)
    return [f"{best} vs {x}" for x in v if x != best]


# --- measurement on a study's dataset -----------------------------------------------------


def samples_of(claim, ds, particles=None, deterministic=False, cache=None):
    """The Samples of ``claim.sides`` in a study's dataset ``ds`` (``particles``: its per-particle
    dataset, for ``fraction_near``).  Seeds that were not needed (``task_status`` 2) are left out;
    failed and missing ones are NaN.  ``cache``: {measurement: DataArray}, shared between claims."""
    cache = {} if cache is None else cache
    keep = [d for d in ds["task_status"].dims]
    out = []
    for side in claim.sides:
        key = side.measurement
        if key not in cache:
            per_particle = qty.QUANTITIES[side.quantity].layout == "per_particle"
            src = particles if per_particle else ds
            if src is None:
                cache[key] = None
            else:
                if per_particle and "box_y" not in src:
                    src = src.assign(box_y=ds["box_y"])
                cache[key] = qty.measure(src, side.quantity, side.variable, dict(side.params), keep)
        out.append(_sample(ds, cache[key], side, deterministic))
    return out


def _sample(ds, measured, side, deterministic):
    status = ds["task_status"].sel(side.coords)
    if measured is None:
        return Sample(np.array([]), np.array([]))
    values = measured.sel(side.coords)
    if "seed" not in status.dims:
        status, values = status.expand_dims(seed=[0]), values.expand_dims(seed=[0])
    else:
        values = values.sel(seed=status.seed)
    used = status.values != TaskState.NOT_NEEDED
    vals = np.where(status.values == TaskState.DONE, values.values, np.nan)[used].astype(float)
    pk = None
    if "packing_hash" in ds:
        p = ds["packing_hash"].sel(side.coords)
        pk = tuple(str(x) for x in (p.values.ravel() if "seed" in p.dims else [p.values.item()]))
        pk = tuple(x for x, u in zip(pk, used) if u)
    return Sample(np.asarray(status.seed.values)[used], vals, pk, exact=deterministic)


def evaluate(claims, ds, particles=None, deterministic=False):
    """The Verdicts of ``claims`` on a study's dataset."""
    cache = {}
    return [decide(c, samples_of(c, ds, particles, deterministic, cache)) for c in claims]


STATE_CODES = {CONTRADICTED: -1, UNRESOLVED: 0, SUPPORTED: 1}


def dataset_variables(verdicts):
    """{name: (dims, values, attrs)} of a study's claims for its dataset, along a ``claim``
    dimension: the verdict, the estimate of the claim's figure, its standard error, the seeds."""
    ids = [v.claim.id for v in verdicts]
    est = [v.tests[0].estimate if len(v.tests) == 1 else np.nan for v in verdicts]
    err = [v.tests[0].error if len(v.tests) == 1 else np.nan for v in verdicts]
    return {
        "claim": (("claim",), np.array(ids, dtype=str), {"long_name": "claim identifier (the study's [[claim]] id)"}),
        "claim_verdict": (("claim",), np.array([STATE_CODES[v.state] for v in verdicts], dtype=np.int8), {
            "units": "1", "long_name": "verdict of the claim", "flag_values": np.array([-1, 0, 1], dtype=np.int8),
            "flag_meanings": "contradicted unresolved supported", "decision_rule": RULE}),
        "claim_estimate": (("claim",), np.array(est, dtype=float), {
            "units": "1", "long_name": "the claim's figure: the difference (in claim_units) or the ratio; "
                                       "NaN for monotone and argmax claims (one figure per pair: see the report)"}),
        "claim_standard_error": (("claim",), np.array([e if math.isfinite(e) else np.nan for e in err], dtype=float), {
            "units": "1", "long_name": "standard error of the claim's figure (in claim_units)"}),
        "claim_n_seeds": (("claim",), np.array([v.n_seeds for v in verdicts], dtype=np.int32), {
            "units": "1", "long_name": "seeds of the claim's smallest selection"}),
        "claim_units": (("claim",), np.array([("1" if v.claim.relation == "ratio" else v.claim.units)
                                              for v in verdicts], dtype=str),
                        {"long_name": "units of the claim's figure and its standard error"}),
    }


def describe(verdicts):
    """Lines for ``chainshear run`` and ``status``: each claim's state, with its figure."""
    lines = []
    for v in verdicts:
        why = f" ({v.reason})" if v.reason else ""
        lines.append(f"  {v.claim.id}: {v.state.upper()}{why}" + (f"; {v.figure}" if v.tests else ""))
    return lines
