"""Accuracy on demand: a study states the error it wants, and seeds are added in rounds where the
target is not yet met, and only there.

A study file asks for it with an ``[accuracy]`` table instead of a ``seed`` axis::

    [accuracy]
    min_seeds = 3          # every sweep point gets at least these (seeds 0, 1, 2)
    max_seeds = 12         # and never more than these
    [[accuracy.target]]
    quantity = "peak"      # peak | peak_strain | plateau | crossing
    variable = "sigma_xy"
    relative_error = 0.03  # standard error over |mean|; or absolute_error (units of the quantity)
    # window = [lo, hi]    # plateau: the mean over it (required); peak, peak_strain: the peak inside it
    # level = 0.5          # crossing: where the variable first falls below it (required)

Quantities are the analysis helpers of :mod:`pipeline.analysis`, measured on each task's own
record (a variable with extra dimensions, such as one value per chain, is averaged over them
first, as the figures do):

    peak          the maximum of the variable          (units of the variable)
    peak_strain   where that maximum is                (units of the sample coordinate)
    plateau       its mean over ``window``             (units of the variable)
    crossing      where it first falls below ``level`` (units of the sample coordinate);
                  a seed that never crosses makes the point's error unknown (not met)

The achieved error of a quantity at a sweep point is the standard error of its seed mean,
s / sqrt(n) with the n - 1 standard deviation s.  A point meets its targets when every
quantity's error is at or below its target (relative: error <= target x |mean|).

Rounds.  Seeds are taken in order (0, 1, 2, ...), so a task is the same scene, with the same
hash, as in a study that lists ``seed = [0, 1, ...]``: the store reuses them both ways.  Round 0
runs ``min_seeds`` seeds at every point.  After a round, a point that misses a target and has n
seeds gets

    n_next = min(max_seeds, max(n + 1, min(ceil(n (error / target)^2), 2 n)))

seeds: the count the current error says it needs (error ~ 1/sqrt(n)), but at most double,
because an error estimated from few seeds is itself uncertain (its relative spread is about
1 / sqrt(2 (n - 1)), 35% at n = 5), so a jump straight to the estimate would overshoot as often
as not.  The decisions depend only on the results of earlier rounds, which are bitwise
reproducible: a rerun, or a resume after a kill, asks for the same seeds in the same order.
:func:`replay` rebuilds every point's rounds from whatever results are at hand.
"""

import dataclasses
import difflib
import enum
import json
import math

import numpy as np

from chainshear.engine import kinds

from .checks import fail as _fail
from .checks import is_int as _is_int
from .checks import is_number as _is_number
from .states import TaskState

#: quantity -> (needs, takes the variable's units?, long-name pattern)
QUANTITIES = {
    "peak": ((), True, "peak of {}"),
    "peak_strain": ((), False, "where the peak of {} is"),
    "plateau": (("window",), True, "plateau of {}"),
    "crossing": (("level",), False, "first crossing of {} below the level"),
}
TARGET_KEYS = ("quantity", "variable", "relative_error", "absolute_error", "window", "level")
ACCURACY_KEYS = ("min_seeds", "max_seeds", "target", "resolve_claims")
MAX_SEEDS = 1000


@dataclasses.dataclass(frozen=True)
class Target:
    quantity: str
    variable: str
    relative_error: float | None = None
    absolute_error: float | None = None
    window: tuple | None = None
    level: float | None = None
    units: str = "1"          # the quantity's declared units (the variable's, or the sample coordinate's)

    @property
    def name(self):
        """The dataset variable of its seed mean, e.g. ``sigma_xy_peak``."""
        return f"{self.variable}_{self.quantity}"

    @property
    def goal(self):
        if self.relative_error is not None:
            return f"relative error <= {self.relative_error:g}"
        return f"error <= {self.absolute_error:g}"

    def allowed(self, mean):
        """The largest standard error that meets this target at a point whose mean is ``mean``."""
        if self.relative_error is not None:
            return self.relative_error * abs(mean) if np.isfinite(mean) else np.nan
        return self.absolute_error

    def measure(self, ds):
        """This quantity on one task's dataset (a float; NaN where it does not exist)."""
        from . import quantities

        params = {k: v for k, v in (("window", self.window), ("level", self.level)) if v is not None}
        return float(quantities.measure(ds, self.quantity, self.variable, params))

    def to_dict(self):
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None and k != "units"}


@dataclasses.dataclass(frozen=True)
class Accuracy:
    targets: tuple
    min_seeds: int
    max_seeds: int
    resolve_claims: bool = False  # unresolved claims get seeds in rounds too (pipeline/claims.py)

    def to_json(self):
        return json.dumps({"min_seeds": self.min_seeds, "max_seeds": self.max_seeds,
                           "targets": [t.to_dict() for t in self.targets],
                           "resolve_claims": self.resolve_claims}, sort_keys=True)


def check_seed_axis(data, where, kind, sweep):
    """Refuse a study that both targets an accuracy and fixes its seeds; returns max_seeds (the
    pool of seeds the study's tasks are made for).  The full check is :func:`parse`."""
    if not isinstance(data, dict):
        _fail(where, "accuracy", data, "must be a table", "write [accuracy] with min_seeds, max_seeds and "
              "[[accuracy.target]] tables")
    if "seed" not in kinds.get(kind).axes:
        _fail(where, "accuracy", None, f"a '{kind}' scene has no seed to add", "remove [accuracy]")
    if not isinstance(sweep, dict):
        return 0
    fixed = ["seed"] if "seed" in sweep else []
    fixed += ["zip" for g in (sweep.get("zip") or []) if isinstance(g, list) and "seed" in g]
    cases = sweep.get("cases")
    fixed += ["cases" for c in (cases if isinstance(cases, list) else []) if isinstance(c, dict) and "seed" in c]
    if fixed:
        _fail(where, f"sweep.{fixed[0]}", "seed", "a study with an accuracy target chooses its seeds itself",
              "remove seed from [sweep] (seeds 0, 1, ... are added in rounds up to accuracy.max_seeds)")
    lo, hi = data.get("min_seeds", 3), data.get("max_seeds", 30)
    for key, v in (("min_seeds", lo), ("max_seeds", hi)):
        if not _is_int(v) or not 2 <= v <= MAX_SEEDS:
            _fail(where, f"accuracy.{key}", v, f"expected a whole number from 2 to {MAX_SEEDS} (a standard error "
                  "needs two seeds)", f"write {key} = {3 if key == 'min_seeds' else 30}")
    if hi < lo:
        _fail(where, "accuracy.max_seeds", hi, f"below min_seeds = {lo}", f"give max_seeds >= {lo}")
    return hi


def parse(data, where, kind, variables, scenes, sweep, claims=()):
    """The validated :class:`Accuracy` of a study's ``[accuracy]`` table.

    ``variables``: {name: (layout, units)} of what the tasks record; ``scenes``: the
    built scenes of the sweep points (for the sample range a window must fall in); ``sweep``:
    the raw ``[sweep]`` table (which must not fix the seeds itself); ``claims``: the study's
    parsed claims (``resolve_claims = true`` needs at least one)."""
    for key in data:
        if key not in ACCURACY_KEYS:
            close = difflib.get_close_matches(str(key), ACCURACY_KEYS, n=1, cutoff=0.5)
            _fail(where, f"accuracy.{key}", data[key], "unknown key",
                  f"did you mean '{close[0]}'?" if close else f"valid keys are {', '.join(ACCURACY_KEYS)}")
    lo, hi = data.get("min_seeds", 3), data.get("max_seeds", 30)
    resolve = data.get("resolve_claims", False)
    if not isinstance(resolve, bool):
        _fail(where, "accuracy.resolve_claims", resolve, "expected true or false", "write resolve_claims = true")
    if resolve and not claims:
        _fail(where, "accuracy.resolve_claims", resolve, "the study has no [[claim]] to resolve",
              "add a [[claim]] table, or remove resolve_claims")
    raw = data.get("target", [] if resolve else None)
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not (raw or resolve):
        _fail(where, "accuracy.target", raw, "no target: an accuracy table needs at least one (or "
              "resolve_claims = true)", 'add [[accuracy.target]] with quantity = "peak", variable = "sigma_xy", '
              'relative_error = 0.03')
    from .convert import SAMPLE_UNITS

    extent = min(kinds.get(kind).extent(sc) for sc in scenes)
    sample_units = SAMPLE_UNITS[kinds.get(kind).sample_dim(scenes[0])][0]
    targets = []
    for k, spec in enumerate(raw):
        targets.append(_target(where, f"accuracy.target[{k}]", spec, variables, extent, sample_units))
    names = [t.name for t in targets]
    for n in names:
        if names.count(n) > 1:
            _fail(where, "accuracy.target", n, "the same quantity is targeted twice", "keep one target per quantity")
    return Accuracy(targets=tuple(targets), min_seeds=lo, max_seeds=hi, resolve_claims=resolve)


def _target(where, at, spec, variables, extent, sample_units):
    if not isinstance(spec, dict):
        _fail(where, at, spec, "must be a table", "write [[accuracy.target]] followed by its keys")
    for key in spec:
        if key not in TARGET_KEYS:
            close = difflib.get_close_matches(str(key), TARGET_KEYS, n=1, cutoff=0.5)
            _fail(where, f"{at}.{key}", spec[key], "unknown key",
                  f"did you mean '{close[0]}'?" if close else f"valid keys are {', '.join(TARGET_KEYS)}")
    q = spec.get("quantity")
    if q not in QUANTITIES:
        close = difflib.get_close_matches(str(q), list(QUANTITIES), n=1, cutoff=0.4)
        _fail(where, f"{at}.quantity", q, "unknown quantity" if q is not None else "missing",
              f"did you mean '{close[0]}'?" if close and q is not None else f"use one of {', '.join(QUANTITIES)}")
    var = spec.get("variable")
    if not isinstance(var, str) or var not in variables:
        close = difflib.get_close_matches(str(var), sorted(variables), n=1, cutoff=0.5)
        _fail(where, f"{at}.variable", var, "no task of this study records that variable" if var is not None
              else "missing", f"did you mean '{close[0]}'?" if close else
              f"use one of {', '.join(sorted(variables))}, or switch its observable on in [scene.observables]")
    if variables[var][0] != "scalar":
        _fail(where, f"{at}.variable", var, "not a time series (a profile or per-particle variable)",
              "target a scalar observable such as "
              + ", ".join(sorted(v for v, (layout, _) in variables.items() if layout == "scalar")))
    rel, ab = spec.get("relative_error"), spec.get("absolute_error")
    if (rel is None) == (ab is None):
        _fail(where, at, spec, "give exactly one of relative_error and absolute_error",
              "e.g. relative_error = 0.03 (3 % of the mean) or absolute_error = 0.05 (units of the quantity)")
    if rel is not None and not (_is_number(rel) and 0 < rel < 1):
        _fail(where, f"{at}.relative_error", rel, "expected a number between 0 and 1", "e.g. relative_error = 0.03")
    if ab is not None and not (_is_number(ab) and ab > 0):
        _fail(where, f"{at}.absolute_error", ab, "expected a positive number", "e.g. absolute_error = 0.05")
    needs = QUANTITIES[q][0]
    for key in ("window", "level"):
        if key in spec and key not in needs and not (key == "window" and q in ("peak", "peak_strain")):
            _fail(where, f"{at}.{key}", spec[key], f"a '{q}' target takes no {key}", f"remove {key}")
        if key in needs and key not in spec:
            _fail(where, f"{at}.{key}", None, f"a '{q}' target needs it",
                  "add window = [2.0, 3.0] (of the sample coordinate)" if key == "window" else "add level = 0.5")
    window = spec.get("window")
    if window is not None:
        if not (isinstance(window, list) and len(window) == 2 and all(_is_number(x) for x in window)
                and 0 <= window[0] < window[1]):
            _fail(where, f"{at}.window", window, "expected two numbers [low, high] with 0 <= low < high",
                  "write window = [2.0, 3.0]")
        if window[0] >= extent:
            _fail(where, f"{at}.window", window, f"starts after the end of the runs ({extent:g})",
                  f"use a window inside [0, {extent:g}]")
        window = (float(window[0]), float(window[1]))
    level = spec.get("level")
    if level is not None and not _is_number(level):
        _fail(where, f"{at}.level", level, "expected a finite number", "write level = 0.5")
    return Target(quantity=q, variable=var, relative_error=None if rel is None else float(rel),
                  absolute_error=None if ab is None else float(ab), window=window,
                  level=None if level is None else float(level),
                  units=variables[var][1] if QUANTITIES[q][1] else sample_units)


# --- rounds --------------------------------------------------------------------------------


class PointState(str, enum.Enum):
    """Where a sweep point's rounds stand (written to the dataset as ``target_met``)."""

    PENDING = "pending"
    RUNNING = "running"      # its current round has seeds to run
    MET = "met"              # every target met
    MAX_SEEDS = "max_seeds"  # stopped at max_seeds without meeting a target
    FAILED = "failed"        # a seed's task failed: the point stops


#: PointState -> target_met flag in the dataset
MET_FLAGS = {PointState.MET: 1, PointState.MAX_SEEDS: 0, PointState.RUNNING: -1, PointState.PENDING: -1,
             PointState.FAILED: -2}


@dataclasses.dataclass
class Point:
    """One sweep point of an accuracy study, as far as its rounds have gone."""

    coords: dict              # the point's sweep coordinates (no seed)
    index: tuple              # its position along the sweep dimensions (no seed)
    pool: list                # its tasks for seeds 0 .. max_seeds - 1, in seed order
    planned: int = 0          # seeds its rounds have asked for so far
    rounds: int = 0
    values: dict = dataclasses.field(default_factory=dict)  # target name -> [per-seed value]
    mean: dict = dataclasses.field(default_factory=dict)
    error: dict = dataclasses.field(default_factory=dict)
    state: PointState = PointState.PENDING
    claim_rounds: int = 0     # rounds in which an unresolved claim raised its seeds

    @property
    def label(self):
        return ", ".join(f"{k}={v}" for k, v in self.coords.items()) or "the base scene"


def _stats(vals):
    v = np.asarray(vals, dtype=float)
    if v.size < 2 or not np.all(np.isfinite(v)):
        return (float(np.nanmean(v)) if np.isfinite(v).any() else np.nan), np.inf
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size))


#: the round rule in words, for the datasets' attributes
RULE = ("seeds 0, 1, ... in rounds: min_seeds first, then per point missing a target "
        "n -> min(max_seeds, max(n + 1, min(ceil(n (error/target)^2), 2 n))); "
        "error = standard error of the seed mean (see pipeline/adaptive.py)")


def next_count(n, ratio, max_seeds):
    """Seeds a point gets after a round that missed its target with ``n`` seeds, where
    ``ratio`` = (achieved error / target), the worst over its targets."""
    want = math.ceil(n * ratio * ratio) if math.isfinite(ratio) else 2 * n
    return min(max_seeds, max(n + 1, min(want, 2 * n)))


def points_of(study):
    """The sweep points of an accuracy study, each with its pool of seed tasks in seed order."""
    pts = {}
    for t in study.tasks:
        key = t.index[:-1]
        if key not in pts:
            pts[key] = Point(coords={k: v for k, v in t.coords.items() if k != "seed"}, index=key, pool=[])
        pts[key].pool.append(t)
    for p in pts.values():
        p.pool.sort(key=lambda t: t.coords["seed"])
    return list(pts.values())


def replay(study, results, failed=(), cache=None):
    """Rebuild every point's rounds from the results at hand.

    ``results``: {task hash: task dataset} (any tasks, more than needed is harmless);
    ``failed``: hashes of failed tasks.  Returns (points, tasks to run next): the tasks of each
    point's current round that are not in ``results``.  ``cache``: a dict kept across calls
    (the runner's rounds) in which each task's measured quantities are kept by task hash.

    With ``resolve_claims``, once every point's targets are settled, the claims are decided on
    the seeds at hand and each unresolved one gives the points it reads more seeds, by the
    same rule, with (z error / distance to the decision) for (error / target)
    (:attr:`pipeline.claims.Verdict.seeds_factor`): a claim's points keep equal seed counts,
    so paired comparisons stay paired.  Like the targets' rounds, these depend only on results
    of earlier rounds."""
    points, todo = _target_rounds(study, results, failed, {} if cache is None else cache)
    if todo or not study.accuracy.resolve_claims:
        return points, todo
    return points, _claim_rounds(study, points, results, failed)


def _target_rounds(study, results, failed, cache):
    acc = study.accuracy
    todo = []
    points = points_of(study)
    for p in points:
        n = acc.min_seeds
        p.rounds = 0
        while True:
            p.planned = n
            seeds = p.pool[:n]
            if any(t.hash in failed for t in seeds):
                p.state = PointState.FAILED
                break
            missing = [t for t in seeds if t.hash not in results]
            done = [t for t in seeds if t.hash in results]
            for tg in acc.targets:
                vals = []
                for t in done:
                    key = (t.hash, tg.name)
                    if key not in cache:
                        cache[key] = tg.measure(results[t.hash])
                    vals.append(cache[key])
                p.values[tg.name] = vals
                p.mean[tg.name], p.error[tg.name] = _stats(vals)
            if missing:
                p.state = PointState.RUNNING
                todo.extend(missing)
                break
            ratio = 0.0
            for tg in acc.targets:
                allowed = tg.allowed(p.mean[tg.name])
                err = p.error[tg.name]
                r = err / allowed if allowed and np.isfinite(allowed) and allowed > 0 else (0.0 if err == 0 else np.inf)
                ratio = max(ratio, r)
            if ratio <= 1.0:
                p.state = PointState.MET
                break
            if n >= acc.max_seeds:
                p.state = PointState.MAX_SEEDS
                break
            n = next_count(n, ratio, acc.max_seeds)
            p.rounds += 1
    return points, todo


def _claim_rounds(study, points, results, failed):
    from . import claims

    acc = study.accuracy
    at = {_key(p.coords): p for p in points}
    while True:
        ds = partial_dataset(study, points, results, failed)
        grew = False
        for v in claims.evaluate(study.claims, ds, deterministic=study.deterministic):
            factor = v.seeds_factor
            if factor == 0.0:
                continue  # decided, or more seeds cannot decide it (a failed task, a value that does not exist)
            pts = [at[_key({d: x for d, x in side.select})] for side in v.claim.sides]
            n = v.n_seeds  # the seeds it was decided on (another claim may have raised them already)
            if n >= acc.max_seeds:
                continue
            want = next_count(n, factor, acc.max_seeds)
            for p in pts:
                if p.planned < want:
                    p.planned, p.claim_rounds, grew = want, p.claim_rounds + 1, True
        todo = [t for p in points for t in p.pool[:p.planned] if t.hash not in results and t.hash not in failed]
        if todo or not grew:
            return todo


def _key(coords):
    return tuple(sorted((k, str(v)) for k, v in coords.items() if k != "seed"))


def view(study, points):
    """The study as its dataset shows it: the seed dimension cut to the seeds some point used."""
    n = max([p.planned for p in points] or [0])
    dims = [(d, (v[:n] if d == "seed" else v)) for d, v in study.dims]
    kept = set(dict(dims)["seed"])
    return dataclasses.replace(study, dims=dims, tasks=[t for t in study.tasks if t.coords["seed"] in kept])


def partial_dataset(study, points, results, failed=()):
    """The study's dataset from the results at hand, as the rounds have planned it: tasks done,
    failed, planned but not done (missing), not planned (not needed)."""
    from .convert import assemble

    v = view(study, points)
    planned = {t.hash for t in planned_tasks(points)}
    state = {t.hash: (TaskState.NOT_NEEDED if t.hash not in planned else TaskState.DONE if t.hash in results
                      else TaskState.FAILED if t.hash in failed else TaskState.MISSING) for t in v.tasks}
    used = {h: results[h] for h, st in state.items() if st == TaskState.DONE}
    return assemble(v, used, state, {})


def planned_tasks(points):
    """Every task the rounds have asked for (done or not)."""
    return [t for p in points for t in p.pool[:p.planned]]


def dataset_variables(study, points):
    """{name: xarray.Variable} to add to an accuracy study's dataset: per point the number of
    seeds, each target quantity's seed mean and achieved error, and whether the target was met."""
    import xarray as xr

    acc = study.accuracy
    dims = [d for d, _ in study.dims if d != "seed"]
    shape = tuple(len(v) for d, v in study.dims if d != "seed")
    n = np.zeros(shape, dtype=np.int32)
    met = np.zeros(shape, dtype=np.int8)
    out = {}
    for p in points:
        n[p.index] = p.planned
        met[p.index] = MET_FLAGS[p.state]
    out["n_seeds"] = xr.Variable(dims, n, {"units": "1", "long_name": "number of seeds run at the sweep point"})
    out["target_met"] = xr.Variable(dims, met, {
        "units": "1", "long_name": "whether every accuracy target is met at the sweep point",
        "flag_values": np.array([-2, -1, 0, 1], dtype=np.int8),
        "flag_meanings": "failed incomplete stopped_at_max_seeds met"})
    for tg in acc.targets:
        mean = np.full(shape, np.nan)
        err = np.full(shape, np.nan)
        for p in points:
            mean[p.index] = p.mean.get(tg.name, np.nan)
            e = p.error.get(tg.name, np.nan)
            err[p.index] = e if np.isfinite(e) else np.nan
        units = tg.units
        long = QUANTITIES[tg.quantity][2].format(tg.variable)
        attrs = {"units": units, "long_name": f"{long}, mean over seeds", "accuracy_target": tg.goal}
        out[tg.name] = xr.Variable(dims, mean, attrs)
        eattrs = {"units": units, "long_name": f"standard error of the {long}, over seeds",
                  "accuracy_target": tg.goal}
        if tg.relative_error is not None:
            eattrs["target_relative_error"] = tg.relative_error
        else:
            eattrs["target_absolute_error"] = tg.absolute_error
        out[f"{tg.name}_error"] = xr.Variable(dims, err, eattrs)
    return out


STATES = {PointState.MET: "target met", PointState.MAX_SEEDS: "NOT MET, stopped at max_seeds",
          PointState.RUNNING: "in progress", PointState.FAILED: "failed (a seed's task failed: see the failures)",
          PointState.PENDING: "pending"}


def describe(points, targets):
    """Lines for ``chainshear run`` and ``status``: per point, its state, seeds done of those
    its rounds asked for, and each target's current value, error and goal."""
    lines = []
    for p in points:
        if not targets:  # seeds for the claims only
            lines.append(f"  {p.label}: {p.planned} seed(s) after {p.claim_rounds + 1} round(s) (for the claims)")
            continue
        parts = []
        for tg in targets:
            m, e = p.mean.get(tg.name, np.nan), p.error.get(tg.name, np.nan)
            if not p.values.get(tg.name):
                parts.append(f"{tg.name}: no seed done yet [{tg.goal}]")
                continue
            rel = f" ({e / abs(m):.1%})" if np.isfinite(e) and np.isfinite(m) and m != 0 else ""
            err = f"{e:.2g}" if np.isfinite(e) else "unknown (fewer than 2 finite values)"
            parts.append(f"{tg.name} = {m:.4g} +- {err}{rel} [{tg.goal}]")
        done = len(next(iter(p.values.values()), []))
        lines.append(f"  {p.label}: {STATES[p.state]}; {done} of {p.planned} seed(s) done after {p.rounds + 1} "
                     f"round(s); " + "; ".join(parts))
    return lines

