"""Study files: a base scene and a sweep, expanded into validated tasks before anything runs.

A study file (TOML)::

    name = "stiffness"                    # optional, defaults to the file name
    description = "..."
    kind = "sheared_packing"              # or "pulled_chain"
    checkpoint_every = 0.5                # strain (time for pulled chains) between checkpoints

    [scene]                               # any scene field; defaults where omitted
    n_particles = 4096
    [scene.protocol]
    rate = 0.05

    [sweep]                               # one axis per key: a list of values
    chain_length = [0, 16, 32, 64]
    seed = [0, 1, 2]
    "chains.bead_radius" = [1.0, 1.2]     # any other scene field, by dotted path
    zip = [["rate", "final_strain"]]      # optional: these axes vary together (one dimension)
    # or: cases = [{rate = 1e-3, chain_length = 0}, ...]   (explicit list, dimension "case")

    [[plot]]                              # figures (see pipeline.plots)
    kind = "lines"
    y = "sigma_xy"
    hue = "chain_length"

Axes combine as a full grid, except axes named together in a ``zip`` group (their lists must
have equal length; the group is one dimension named after its first axis, which must list
distinct values, the others become coordinates along it and may repeat values) and ``cases``.
Every task's scene is built and validated -- including the stability bound and the chain
placement -- when the study is loaded.
"""

import copy
import dataclasses
import difflib
import itertools
import math
import os
import re
import tomllib

from chainshear.engine import SceneError, kinds, scene_from_dict
from chainshear.engine.fields import field_paths

from .checks import fail as _fail
from .checks import is_number as _is_number
from .checks import on_axis as _on_axis
from .convert import RESULT_FORMAT, trajectory_key
from .errors import StudyError
from .hashing import digest


def axes_of(kind):
    """Named sweep axes of a scene kind: {name: dotted scene path} (declared by the kind)."""
    return {name: spec[0] for name, spec in kinds.get(kind).axes.items()}


#: dimension names the datasets use for samples and per-sample axes; no sweep axis may take them
RESERVED = ("strain", "strain_path", "time", "pull_time", "y", "chain", "particle", "bead")
TOP_KEYS = ("name", "description", "kind", "checkpoint_every", "scene", "sweep", "plot", "report", "accuracy",
            "claim")
#: what a [report] table may say: how ``chainshear report`` shows the study
REPORT_KEYS = {
    "section": "the heading of the study's section (default: its description)",
    "figures": "the names of its [[plot]] figures to embed (default: all of them)",
    "fixed_seeds_study": "an accuracy study: the study of the same scenes on fixed seeds, to set beside it",
    "seed_spread_study": "a time-step ladder (an 'accuracy' plot): the study of the seed spread against N "
                         "that completes its table of what an error costs",
}


@dataclasses.dataclass(frozen=True)
class Task:
    """One run of a study: its resolved scene (as a dict), its place in the sweep, its hash
    (of the resolved scene, its packing's identity and the task-file layout version)."""

    scene: dict
    coords: dict          # dimension -> value of this task's point in the sweep
    index: tuple          # position along each sweep dimension
    hash: str
    packing_hash: str | None
    cost: tuple = (0.0, 0.0, 0.0)  # (particle-steps, run core-seconds, preparation core-seconds), estimated
    trajectory: tuple = (None, None)  # (trajectory key, extent): see convert.trajectory_key

    def build_scene(self):
        return scene_from_dict(self.scene)


@dataclasses.dataclass
class Study:
    name: str
    path: str | None
    text: str
    kind: str
    description: str
    base: dict
    dims: list            # [(dimension name, [values])]
    extra_coords: dict    # coordinate name -> (dimension, [values]) for zipped axes and cases
    tasks: list
    plots: list
    report: dict
    checkpoint_every: float
    accuracy: object = None   # an adaptive.Accuracy: seeds added in rounds (the last dimension is seed)
    claims: tuple = ()        # its claims.Claim: what it expects, decided from its seeds
    deterministic: bool = False  # its kind draws no random number (one run is exact)

    @property
    def hash(self):
        return digest({"name": self.name, "tasks": [t.hash for t in self.tasks]})

    @property
    def shape(self):
        return tuple(len(v) for _, v in self.dims)


def _set_path(d, path, value):
    keys = path.split(".")
    cur = d
    for k in keys[:-1]:
        nxt = cur.get(k)
        if not isinstance(nxt, dict):
            nxt = {}
            cur[k] = nxt
        cur = nxt
    cur[keys[-1]] = value


def _axis_path(kind, name, where):
    axes = axes_of(kind)
    if name.replace(".", "_") in RESERVED:
        _fail(where, f"sweep.{name}", None, "this name is a dimension of every dataset",
              "use final_strain for the strain a run ends at" if name == "strain" else "use the dotted scene path")
    if name in axes:
        return axes[name]
    paths = field_paths(kinds.get(kind).scene_class)
    if name in paths:
        return name
    close = difflib.get_close_matches(name, list(axes) + paths, n=1, cutoff=0.5)
    fix = (f"did you mean '{close[0]}'?" if close else
           f"use a named axis ({', '.join(axes)}) or a dotted scene field such as 'chains.bead_radius'")
    _fail(where, f"sweep.{name}", None, "unknown sweep axis", fix)


#: the integers a dataset coordinate can hold: CF-1.8 has no 64-bit integers, so the store writes
#: integer coordinates (sweep values such as seeds) as 32-bit
COORD_INT_RANGE = (-(2**31 - 1), 2**31 - 1)  # symmetric, as pipeline.cf checks |value| < 2**31
#: what a study or figure name may be: it becomes a file name in the store (``<name>.nc``,
#: ``figures/<study>-<name>.png``), so no path separators, no leading dot, nothing a shell or
#: another file system would read otherwise
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}$")


def _check_name(where, field, name):
    if not isinstance(name, str) or not SAFE_NAME.match(name) or name.endswith("."):
        _fail(where, field, name, "not a usable name (it becomes a file name in the store)",
              "use up to 100 letters, digits, '_', '-', '+' and '.', starting with a letter or digit")


def _check_int(where, field, v):
    lo, hi = COORD_INT_RANGE
    if isinstance(v, int) and not isinstance(v, bool) and not lo <= v <= hi:
        _fail(where, field, v, f"beyond the 32-bit integers a dataset coordinate holds ({lo} to {hi})",
              "use a smaller integer (for seeds: any value below 2**31 gives an independent sample)")


def _check_values(where, name, values, unique=True):
    """An axis' list of values; ``unique`` False for a zipped axis that is not its group's
    dimension (its values label the dimension's points, which the first axis keeps distinct)."""
    if not isinstance(values, list):
        _fail(where, f"sweep.{name}", values, "an axis must be a list of values", f"write {name} = [{values!r}]")
    if not values:
        _fail(where, f"sweep.{name}", values, "empty sweep axis", "give at least one value, or remove the axis")
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            _fail(where, f"sweep.{name}", v, "not a finite number", "use finite values")
        _check_int(where, f"sweep.{name}", v)
    if unique and len(set(map(repr, values))) != len(values):
        _fail(where, f"sweep.{name}", values, "repeated values", "list each value once")


#: the type of each [[plot]] key's value (beyond the keys that name dimensions)
_RANGE_KEYS = ("xlim", "ylim", "window", "fit_range")
_BOOL_KEYS = ("logx", "logy", "animate")
_NUMBER_KEYS = ("box_y", "default_dt")
_STRING_KEYS = ("title", "name", "y", "x", "hue", "spread", "col", "frame", "style")


def _check_plot_values(where, k, spec, dims, extra, variables):
    """Every value of a [[plot]] table, before any task runs: types, ranges, the selection
    against the sweep's own axes, and y against the variables the tasks record."""
    at = f"plot[{k}]"
    for key in _STRING_KEYS:
        if key in spec and not isinstance(spec[key], str):
            _fail(where, f"{at}.{key}", spec[key], "expected a string", f'write {key} = "..." (quoted)')
    if "name" in spec:
        _check_name(where, f"{at}.name", spec["name"])
    for key in _BOOL_KEYS:
        if key in spec and not isinstance(spec[key], bool):
            _fail(where, f"{at}.{key}", spec[key], "expected true or false", f"write {key} = true")
    for key in _NUMBER_KEYS:
        if key in spec and not _is_number(spec[key]):
            _fail(where, f"{at}.{key}", spec[key], "expected a finite number", f"write {key} = 0.5")
    if "at" in spec:
        v = spec["at"]
        vs = v if isinstance(v, list) else [v]
        if not vs or not all(_is_number(x) for x in vs):
            _fail(where, f"{at}.at", v, "expected a finite number or a list of them", "write at = 0.5 or at = [0.1, 1.0]")
    for key in _RANGE_KEYS:
        if key in spec:
            v = spec[key]
            if not (isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v) and v[0] < v[1]):
                _fail(where, f"{at}.{key}", v, "expected two finite numbers [low, high] with low < high",
                      f"write {key} = [0.0, 1.0]")
    if spec.get("logx") and "xlim" in spec and spec["xlim"][0] <= 0:
        _fail(where, f"{at}.xlim", spec["xlim"], "a log axis cannot start at or below 0",
              "start the range above 0, e.g. xlim = [0.01, 1.0]")
    if spec.get("logy") and "ylim" in spec and spec["ylim"][0] <= 0:
        _fail(where, f"{at}.ylim", spec["ylim"], "a log axis cannot start at or below 0", "start the range above 0")
    if "y" in spec and variables and spec["y"] not in variables:
        close = difflib.get_close_matches(spec["y"], sorted(variables), n=1, cutoff=0.5)
        _fail(where, f"{at}.y", spec["y"], "no task of this study records that variable",
              f"did you mean '{close[0]}'?" if close else
              f"use one of {', '.join(sorted(variables))}, or switch its observable on in [scene.observables]")
    sel = spec.get("sel")
    if sel is None:
        return
    if not isinstance(sel, dict) or not sel:
        _fail(where, f"{at}.sel", sel, "expected a table of dimension = value", "write sel = { seed = 0 }")
    axes = dict(dims)
    axes.update({name: values for name, (_, values) in extra.items()})
    for d, v in sel.items():
        if d not in axes:
            close = difflib.get_close_matches(str(d), list(axes), n=1, cutoff=0.5)
            _fail(where, f"{at}.sel.{d}", v, "not a dimension of this study",
                  f"did you mean '{close[0]}'?" if close else
                  f"select one of {', '.join(axes) or '(none: the study has no sweep; drop sel)'}")
        values = axes[d]
        if isinstance(v, list):
            _fail(where, f"{at}.sel.{d}", v, "selects several values", f"select one, e.g. {d} = {values[0]!r}")
        if all(_is_number(x) for x in values) and not _is_number(v):
            _fail(where, f"{at}.sel.{d}", v, f"expected a number (the {d} axis holds numbers)",
                  f"write {d} = {values[0]!r} (unquoted)")
        if _on_axis(v, values) is None:
            _fail(where, f"{at}.sel.{d}", v, f"not a value of the {d} axis", f"use one of {values}")


#: beyond these a study is refused unless the user says it is meant (``--allow-expensive``)
MAX_TASK_CORE_SECONDS = 7 * 86400
MAX_STUDY_CORE_SECONDS = 30 * 86400


def estimate(study, tasks=None):
    """{"tasks", "particle_steps", "core_seconds", "longest_task"} of a study's ``tasks`` (all by
    default) at the engine's measured speed (each distinct packing prepared once)."""
    tasks = study.tasks if tasks is None else tasks
    ps = run_s = longest = 0.0
    prep = {}
    for t in tasks:
        a, b, c = t.cost
        ps += a
        run_s += b
        longest = max(longest, b)
        prep[t.packing_hash or t.hash] = c
    return {"tasks": len(tasks), "particle_steps": ps, "core_seconds": run_s + sum(prep.values()),
            "longest_task": longest}


def _duration(seconds):
    for unit, size in (("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.2g} s"


def describe_cost(study, workers, tasks=None):
    e = estimate(study, tasks)
    return (f"{e['particle_steps']:.3g} particle-steps, ~{_duration(e['core_seconds'])} of core "
            f"time at this engine's measured speed (~{_duration(e['core_seconds'] / max(workers, 1))} on "
            f"{workers} worker(s))")


def check_cost(study, allow_expensive=False):
    """Refuse a study whose estimated cost is beyond reason, with its estimate."""
    if allow_expensive:
        return
    e = estimate(study)
    if e["longest_task"] > MAX_TASK_CORE_SECONDS or e["core_seconds"] > MAX_STUDY_CORE_SECONDS:
        raise StudyError(f"{study.path or study.name}: the study would take ~{_duration(e['core_seconds'])} of core "
                         f"time (its longest task ~{_duration(e['longest_task'])}; limits {_duration(MAX_STUDY_CORE_SECONDS)}"
                         f" and {_duration(MAX_TASK_CORE_SECONDS)}). Fix: shorten the runs or the sweep, or pass "
                         "--allow-expensive if it is meant")


def load_study(path, seed_offset=0, resolve_claims=0):
    """Read and validate a study file; returns a :class:`Study` or raises :class:`StudyError`.
    ``seed_offset``: added to every seed the study names (its seed axis, its cases, its base
    scene's seed, an accuracy target's pool), to repeat a study on unused seeds.
    ``resolve_claims``: a study with claims and fixed seeds becomes one whose unresolved claims
    get more seeds, from its own seeds up to this many (see :func:`_resolving`)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as err:
        raise StudyError(f"{path}: cannot read the study file ({err.strerror})") from None
    try:
        data = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise StudyError(f"{path}: not valid TOML ({err}). Fix: check the syntax near that line") from None
    default_name = os.path.splitext(os.path.basename(path))[0]
    return parse_study(data, where=str(path), text=raw.decode(), default_name=default_name, path=str(path),
                       seed_offset=seed_offset, resolve_claims=resolve_claims)


def _offset_seeds(data, kind, offset, where):
    """A copy of a study's table with every seed it names moved by ``offset``."""
    if not offset or kinds.get(kind).deterministic:  # a deterministic kind's seed is unused
        return data
    if "seed" not in axes_of(kind):
        _fail(where, "seed_offset", offset, f"a '{kind}' scene has no seed", "run it without a seed offset")
    data = copy.deepcopy(data)
    path = axes_of(kind)["seed"]
    scene = data.setdefault("scene", {})
    if isinstance(scene, dict):
        scene[path] = (scene.get(path, 0) if isinstance(scene.get(path, 0), int) else 0) + offset
    sweep = data.get("sweep")
    if isinstance(sweep, dict):
        if isinstance(sweep.get("seed"), list):
            sweep["seed"] = [s + offset if isinstance(s, int) and not isinstance(s, bool) else s for s in sweep["seed"]]
        for c in sweep.get("cases", []) if isinstance(sweep.get("cases"), list) else []:
            if isinstance(c, dict) and isinstance(c.get("seed"), int):
                c["seed"] += offset
    plots = data.get("plot", [])
    for spec in [plots] if isinstance(plots, dict) else plots if isinstance(plots, list) else []:
        sel = spec.get("sel") if isinstance(spec, dict) else None
        if isinstance(sel, dict) and isinstance(sel.get("seed"), int):  # "the first seed" stays the first
            sel["seed"] += offset
    return data


def _resolving(data, kind, max_seeds, where):
    """(data, first seed of the pool): a study with claims and fixed seeds turned into one whose
    unresolved claims get seeds in rounds (``[accuracy] resolve_claims``), from its own seeds (the
    first round: the same tasks, the same hashes, so a store reuses them) up to ``max_seeds``.
    Studies without claims, and deterministic kinds, are left as they are."""
    if not max_seeds or "claim" not in data or kinds.get(kind).deterministic:
        return data, None
    data = copy.deepcopy(data)
    if isinstance(data.get("accuracy"), dict):
        data["accuracy"]["resolve_claims"] = True
        return data, None
    sweep = data.get("sweep", {})
    seeds = sweep.get("seed") if isinstance(sweep, dict) else None
    in_groups = isinstance(sweep, dict) and ("seed" in str(sweep.get("zip", "")) or "seed" in str(sweep.get("cases", "")))
    if in_groups or (seeds is not None and (not isinstance(seeds, list) or not seeds or not all(
            isinstance(x, int) and not isinstance(x, bool) for x in seeds) or seeds != list(range(seeds[0], seeds[0] + len(seeds))))):
        _fail(where, "sweep.seed", seeds, "--resolve-claims adds seeds after a plain run of consecutive seeds",
              "list the seeds as seed = [0, 1, 2] in [sweep] (not in zip or cases), or run without --resolve-claims")
    if seeds is None:
        base = data.get("scene", {}).get(axes_of(kind)["seed"], 0) if isinstance(data.get("scene"), dict) else 0
        seeds = [base]
    else:
        del sweep["seed"]
    if max_seeds < max(2, len(seeds)):
        _fail(where, "--resolve-claims", max_seeds, f"fewer than the study's {len(seeds)} seeds (at least 2)",
              f"give at least {max(2, len(seeds))}")
    data["accuracy"] = {"min_seeds": max(2, len(seeds)), "max_seeds": max_seeds, "resolve_claims": True}
    return data, seeds[0]


def _parse_report(where, raw, plots):
    if not isinstance(raw, dict):
        _fail(where, "report", raw, "must be a table", "write [report] with " + ", ".join(REPORT_KEYS))
    for key, v in raw.items():
        if key not in REPORT_KEYS:
            close = difflib.get_close_matches(str(key), list(REPORT_KEYS), n=1, cutoff=0.5)
            _fail(where, f"report.{key}", v, "unknown key", f"did you mean '{close[0]}'?" if close else
                  "valid keys are " + "; ".join(f"{k} ({d})" for k, d in REPORT_KEYS.items()))
        if key == "figures":
            names = [p.get("name", p.get("style", "lines") + str(k)) for k, p in enumerate(plots) if isinstance(p, dict)]
            if not isinstance(v, list) or any(f not in names for f in v):
                _fail(where, "report.figures", v, "not a list of this study's figure names",
                      f"list some of {', '.join(names) or '(no [[plot]] here)'}")
        elif key == "section":
            if not isinstance(v, str) or not v.strip():
                _fail(where, "report.section", v, "expected a non-empty string", 'write section = "Fig. 1"')
        else:
            _check_name(where, f"report.{key}", v)
    return dict(raw)


def parse_study(data, where="<study>", text="", default_name="study", path=None, seed_offset=0, resolve_claims=0):
    """A validated :class:`Study` from a study file's table ``data`` (``where`` names it in errors);
    ``seed_offset`` and ``resolve_claims`` as for :func:`load_study`."""
    kind, data, first_seed = _header(data, where, seed_offset, resolve_claims)
    name = data.get("name", default_name)
    _check_name(where, "name", name)
    base, ck, sweep = _scene_table(data, where, kind)
    max_seeds = None
    if "accuracy" in data:  # the seeds are the study's to choose: refused in [sweep] before anything else
        from .adaptive import check_seed_axis

        max_seeds = check_seed_axis(data["accuracy"], where, kind, sweep)
    dims, extra, points = _dimensions(where, kind, sweep)
    if max_seeds is not None:  # the pool of seeds an accuracy target may draw on, in order
        pool = list(range(first_seed, first_seed + max_seeds))
        dims.append(("seed", pool))
        points.append([{_axis_path(kind, "seed", where): s} for s in pool])
    tasks, variables, built = _tasks(where, kind, base, dims, points)
    plots = data.get("plot", [])
    plots = [plots] if isinstance(plots, dict) else plots
    _check_plots(where, plots, dims, extra, variables)
    report = _parse_report(where, data.get("report", {}), plots)
    claims = _parse_claims(where, data["claim"], kind, dims, variables, built, tasks) if "claim" in data else ()
    accuracy = None
    if max_seeds is not None:
        from .adaptive import parse as parse_accuracy

        accuracy = parse_accuracy(data["accuracy"], where, kind, variables, built, data.get("sweep", {}), claims)
    return Study(name=name, path=path, text=text, kind=kind, description=str(data.get("description", "")),
                 base=base, dims=dims, extra_coords=extra, tasks=tasks, plots=plots, report=report,
                 checkpoint_every=float(ck), accuracy=accuracy, claims=claims,
                 deterministic=kinds.get(kind).deterministic)


def _header(data, where, seed_offset, resolve_claims):
    """(kind, the table with its seeds moved and claims to resolve, the first seed of a pool)."""
    for key in data:
        if key not in TOP_KEYS:
            close = difflib.get_close_matches(key, TOP_KEYS, n=1, cutoff=0.5)
            _fail(where, key, data[key], "unknown key", f"did you mean '{close[0]}'?" if close else
                  f"valid keys are {', '.join(TOP_KEYS)}")
    kind = data.get("kind", kinds.DEFAULT)
    if kind not in kinds.KINDS:
        _fail(where, "kind", kind, "unknown study kind", f"use one of {', '.join(kinds.KINDS)}")
    data = _offset_seeds(data, kind, seed_offset, where)
    data, first_seed = _resolving(data, kind, resolve_claims, where)
    return kind, data, seed_offset if first_seed is None else first_seed


def _scene_table(data, where, kind):
    """(base scene dict with its kind, checkpoint interval, a copy of the [sweep] table)."""
    if "scene" not in data and "sweep" not in data:
        _fail(where, "scene", None, "the study declares nothing to run (no [scene] table and no [sweep])",
              "add a [scene] table with the fields to set (e.g. n_particles = 1024) and, for a sweep, a [sweep] "
              "table; every field has a default, so [scene] may be as short as one line")
    base = data.get("scene", {})
    if not isinstance(base, dict):
        _fail(where, "scene", base, "must be a table", "write [scene] with scene fields below it")
    base = dict(base, kind=kind)
    ck = data.get("checkpoint_every", kinds.get(kind).checkpoint_every)
    if isinstance(ck, bool) or not isinstance(ck, (int, float)) or not ck > 0:
        _fail(where, "checkpoint_every", ck, "must be a positive number", "e.g. 0.5 (strain units)")
    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict):
        _fail(where, "sweep", sweep, "must be a table", "write [sweep] with one list per axis")
    return base, ck, dict(sweep)


def _dimensions(where, kind, sweep):
    """(dims, extra coordinates, points) of a [sweep] table: ``points`` holds, per dimension,
    the {scene path: value} each of its values sets."""
    sweep = dict(sweep)
    zips = sweep.pop("zip", [])
    cases = sweep.pop("cases", None)
    dims, extra, points = [], {}, []
    if cases is not None:
        _cases(where, kind, cases, dims, extra, points)
    if not isinstance(zips, list) or not all(isinstance(g, list) and g for g in zips):
        _fail(where, "sweep.zip", zips, "must be a list of lists of axis names", 'write zip = [["rate", "final_strain"]]')
    zipped = {n for g in zips for n in g}
    for n in zipped:
        if n not in sweep:
            _fail(where, "sweep.zip", n, "names an axis that is not in the sweep", f"add {n} = [...] to [sweep]")
    # a zip group is one dimension named after the axis of the group that comes first in [sweep];
    # only that axis must list distinct values (rate = [1e-3, 1e-2] may share final_strain = 2.0)
    leaders = {next(n for n in sweep if n in g) for g in zips}
    for axis, values in sweep.items():
        _check_values(where, axis, values, unique=axis not in zipped or axis in leaders)
        _axis_path(kind, axis, where)
    done = set()
    for axis in sweep:
        if axis in done:
            continue
        group = next((g for g in zips if axis in g), [axis])
        if len({len(sweep[n]) for n in group}) != 1:
            _fail(where, "sweep.zip", group, "zipped axes must have lists of equal length",
                  "give every axis of the group the same number of values")
        dim = axis.replace(".", "_")
        dims.append((dim, list(sweep[axis])))
        points.append([{_axis_path(kind, n, where): sweep[n][k] for n in group} for k in range(len(sweep[axis]))])
        for n in group:
            if n != axis:
                extra[n.replace(".", "_")] = (dim, list(sweep[n]))
        done.update(group)
    return dims, extra, points


def _cases(where, kind, cases, dims, extra, points):
    """The ``case`` dimension of an explicit list of cases (into dims, extra, points)."""
    if not isinstance(cases, list) or not cases or not all(isinstance(c, dict) for c in cases):
        _fail(where, "sweep.cases", cases, "must be a non-empty list of tables",
              "write cases = [{rate = 0.01, chain_length = 0}, ...]")
    names = sorted({k for c in cases for k in c})
    for n in names:
        _axis_path(kind, n, where)
        for c in cases:
            if n not in c:
                _fail(where, f"sweep.cases[...].{n}", None, "every case must set the same axes",
                      f"add {n} to every case")
            _check_int(where, f"sweep.cases[...].{n}", c[n])
    dims.append(("case", list(range(len(cases)))))
    points.append([{_axis_path(kind, n, where): c[n] for n in names} for c in cases])
    for n in names:
        extra[n.replace(".", "_")] = ("case", [c[n] for c in cases])


def _tasks(where, kind, base, dims, points):
    """(tasks, {variable: (layout, units)} some task records, the built scenes): every point of
    the sweep built and validated as a scene, hashed with its packing's identity."""
    tasks, seen, variables, built = [], {}, {}, []
    for index in itertools.product(*[range(len(p)) for p in points]) if points else [()]:
        scene = copy.deepcopy(base)
        for d, k in enumerate(index):
            for field_path, value in points[d][k].items():
                _set_path(scene, field_path, value)
        coords = {dims[d][0]: dims[d][1][k] for d, k in enumerate(index)}
        label = ", ".join(f"{k}={v}" for k, v in coords.items()) or "the base scene"
        try:
            sc = scene_from_dict(scene)
        except SceneError as err:
            raise StudyError(f"{where}: task ({label}): {err}") from None
        resolved = sc.to_dict()
        catalogue = kinds.of(sc).catalogue
        built.append(sc)
        for obs in sc.observables.active(sc.features()):
            variables.update({v.name: (catalogue[obs].layout, v.units) for v in catalogue[obs].variables})
        pk = sc.packing_dict()
        pk_hash = digest(pk) if pk is not None else None
        # the packing's identity is part of the task's: a new preparation recomputes its runs
        h = digest({"scene": resolved, "result_format": RESULT_FORMAT, "packing": pk_hash})
        if h in seen:
            raise StudyError(f"{where}: tasks ({seen[h]}) and ({label}) are the same scene. Fix: make the "
                             "sweep values differ in the scene they set")
        seen[h] = label
        tasks.append(Task(scene=resolved, coords=coords, index=tuple(index), hash=h,
                          packing_hash=pk_hash, cost=kinds.of(sc).cost(sc), trajectory=trajectory_key(sc, pk_hash)))
    return tasks, variables, built


def _check_plots(where, plots, dims, extra, variables):
    """Each [[plot]] table against its style's declaration (pipeline.plotstyles) and the study."""
    from . import plots as _styles  # noqa: F401  (registers the plot styles; imports no matplotlib)
    from .plotstyles import CHOICES, KEYS, REQUIRED, STYLES

    for k, spec in enumerate(plots):
        if not isinstance(spec, dict):
            _fail(where, f"plot[{k}]", spec, "must be a table", "write [[plot]] followed by its keys")
        if "kind" in spec:  # before 0.3 a figure's style was its "kind", the word for the scene kind
            _fail(where, f"plot[{k}].kind", spec["kind"], "a figure's kind is called its style now",
                  f"write style = {spec['kind']!r}")
        pk = spec.get("style", "lines")
        if pk not in STYLES:
            close = difflib.get_close_matches(str(pk), list(STYLES), n=1, cutoff=0.4)
            _fail(where, f"plot[{k}].style", pk, "unknown plot style",
                  f"did you mean '{close[0]}'?" if close else f"use one of {', '.join(STYLES)}")
        for key in spec:
            if key not in KEYS[pk]:
                close = difflib.get_close_matches(str(key), list(KEYS[pk]), n=1, cutoff=0.5)
                _fail(where, f"plot[{k}].{key}", spec[key], f"not a key of a '{pk}' plot",
                      f"did you mean '{close[0]}'?" if close else f"use one of {', '.join(KEYS[pk])}")
        for key, allowed in CHOICES[pk].items():
            if key in spec and spec[key] not in allowed:
                _fail(where, f"plot[{k}].{key}", spec[key], f"not a choice of a '{pk}' plot",
                      f"use one of {', '.join(map(repr, allowed))}")
        for key in REQUIRED[pk]:
            if key not in spec:
                _fail(where, f"plot[{k}].{key}", None, f"a '{pk}' plot needs it",
                      f"add {key} = one of {', '.join(d for d, _ in dims)}")
        for key in ("hue", "spread", "col") + (("x",) if "x" in REQUIRED[pk] else ()):
            if key in spec and spec[key] not in [d for d, _ in dims] + list(extra):
                _fail(where, f"plot[{k}].{key}", spec[key], "is not a dimension of this study",
                      f"use one of {', '.join(d for d, _ in dims)}")
        _check_plot_values(where, k, spec, dims, extra, variables)


def _parse_claims(where, raw, kind, dims, variables, scenes, tasks):
    from . import claims
    from .convert import SAMPLE_UNITS

    k = kinds.get(kind)
    ctx = claims.Context(where=where, dims=tuple((d, tuple(v)) for d, v in dims), variables=variables,
                         sample_units=SAMPLE_UNITS[k.sample_dim(scenes[0])][0],
                         extents=tuple((t.coords, k.extent(sc)) for t, sc in zip(tasks, scenes)))
    return claims.parse(raw, ctx)
