"""Engine results to labelled xarray datasets, and task datasets to one study dataset.

The engine declares each variable's units, long name and extra dimensions; this module only
names the sample dimensions and carries those declarations into CF attributes.

Sample dimensions: observables recorded on the same steps share one dimension.  The main one
is ``strain`` for steady shear, ``strain_path`` (accumulated |strain|, with ``strain`` as a
coordinate along it) for cyclic shear and ``pull_time`` for the pulled chain (not ``time``: CF
reserves that name for calendar time, see pipeline/cf.py); the velocity profile
gets ``profile_<main>``, snapshots ``snapshot_<main>``, and any scalar observable on a
different cadence ``<observable>_<main>``.
"""

import json

import numpy as np
import xarray as xr

from chainshear.engine import kinds
from chainshear.engine.catalogue import PER_PARTICLE, PROFILE

from .states import FLAG_MEANINGS, FLAG_VALUES, TaskState

#: version of the task-file layout; part of every task's identity, so a layout change recomputes
RESULT_FORMAT = 5  # 5: the force sums run block by block (numerics.block_rows), the same bits on
#   any number of threads: the same physics, a different summation order; 4: a task's identity includes its packing's (which now names the preparation
#   algorithm, engine.packing.PREPARATION, and every field FIRE reads), so a new preparation
#   recomputes the runs on it; 3: the neighbour list moves fast bulk particles to its plane part
#   (numerics.fast_deviation): the same physics, a different summation order; 2: the pulled
#   chain's sample dimension is pull_time
SAMPLE_UNITS = {"strain": ("1", "shear strain"), "strain_path": ("1", "accumulated |shear strain|"),
                "pull_time": ("time", "time since the pull began")}
#: which array of the engine's sample grid each sample dimension holds
SAMPLE_KEYS = {"strain": "strain", "strain_path": "strain_path", "pull_time": "time"}
#: figure labels of the sample dimensions (variables bring their own, declared with them)
SAMPLE_SYMBOLS = {"strain": r"$\gamma$", "strain_path": r"accumulated $|\gamma|$", "pull_time": "t"}


def result_to_dataset(result, attrs=None):
    """(task dataset, per-particle dataset or None) for one engine :class:`Result`.

    Every observable's layout comes from its declaration in the scene kind's catalogue."""
    scene = result.scene
    kind = kinds.of(scene)
    main = kind.sample_dim(scene)
    layout = {name: kind.catalogue[name].layout for name in result.samples}
    groups = _sample_dims(kind, main, {obs: smp["step"] for obs, smp in result.samples.items()})
    data_vars, coords = {}, {}
    pvars, pcoords = {}, {}
    for obs, dim in groups.items():
        smp = result.samples[obs]
        target_v, target_c = (pvars, pcoords) if layout[obs] == PER_PARTICLE else (data_vars, coords)
        key = SAMPLE_KEYS[main]
        units, long_name = SAMPLE_UNITS[main]
        target_c[dim] = xr.Variable(dim, smp[key], {"units": units, "long_name": long_name,
                                                     "symbol": SAMPLE_SYMBOLS[main]})
        if main != "pull_time" and dim == main:
            target_c["time"] = xr.Variable(dim, smp["time"], {"units": "time", "long_name": "time"})
        if main == "strain_path":
            target_c[f"{dim}_strain" if dim != main else "strain"] = xr.Variable(
                dim, smp["strain"], {"units": "1", "long_name": "shear strain"})
    for var, (obs, extra_dims, units, long_name, symbol) in result.meta.items():
        if obs not in groups:
            continue
        dims = (groups[obs],) + tuple(extra_dims)
        target = pvars if layout[obs] == PER_PARTICLE else data_vars
        vattrs = {"units": units, "long_name": long_name}  # not ``attrs``: that is the caller's, for the dataset
        if symbol:
            vattrs["symbol"] = symbol
        target[var] = xr.Variable(dims, result.data[var], vattrs)
    for dim, (values, units, long_name) in result.coords.items():
        coords[dim] = xr.Variable(dim, values, {"units": units, "long_name": long_name})
    if pvars:
        for name, (values, units, long_name) in result.particle_fields.items():
            pvars[name] = xr.Variable("particle", values, {"units": units, "long_name": long_name})
    common = {
        "scene_json": json.dumps(scene.to_dict(), sort_keys=True),
        "wall_time": float(result.wall_time),
        "core_time": float(result.core_time),
        "n_steps": int(result.n_steps),
        "n_builds": int(result.n_builds),
        "box_x": float(result.box[0]),
        "box_y": float(result.box[1]),
    }
    common.update(attrs or {})
    for target_v, target_c in ((data_vars, coords), (pvars, pcoords)):  # index every extra dimension
        for v in list(target_v.values()):
            for d, n in zip(v.dims, v.shape):
                if d not in target_c:
                    target_c[d] = xr.Variable(d, np.arange(n), {"long_name": f"{d} index"})
    ds = xr.Dataset(data_vars, coords=coords, attrs=dict(common))
    pds = xr.Dataset(pvars, coords=pcoords, attrs=dict(common)) if pvars else None
    return ds, pds


def _sample_dims(kind, main, steps):
    """{observable: its sample dimension}, from each observable's sample steps (in the run's
    order): scalar observables on the first one's steps share ``main``."""
    layout = {name: kind.catalogue[name].layout for name in steps}
    first_scalar = next((o for o in steps if layout[o] not in (PER_PARTICLE, PROFILE)), None)
    groups = {}
    for obs, st in steps.items():
        if layout[obs] == PER_PARTICLE:
            groups[obs] = f"{obs}_{main}"
        elif layout[obs] == PROFILE:
            groups[obs] = f"profile_{main}"
        elif first_scalar is not None and np.array_equal(st, steps[first_scalar]):
            groups[obs] = main
        else:
            groups[obs] = f"{obs}_{main}"
    return groups


def trajectory_key(scene, packing_hash):
    """The identifier of ``scene``'s trajectory (every field but its length and observables,
    see :attr:`engine.kinds.SceneKind.trajectory`, and the identity of the packing it starts
    from, ``packing_hash``) and its extent; (None, None) for a kind whose runs are not cut from
    longer ones.  The packing is part of the key because the scene does not name the
    preparation algorithm (``engine.packing.PREPARATION``): without it, after a new preparation
    a shorter run would be cut from a longer one made on the old packings."""
    from .hashing import digest

    kind = kinds.of(scene)
    if kind.trajectory is None:
        return None, None
    key, per_step, _ = kind.trajectory(scene)
    return digest({"trajectory": key, "per_step": per_step, "result_format": RESULT_FORMAT,
                   "packing": packing_hash}), kind.extent(scene)


def cut(long_ds, scene, plan):
    """The task dataset of ``scene`` cut from ``long_ds``, the dataset of a longer run of the same
    trajectory; ``plan`` is :func:`engine.prefix_samples` (scene, long scene).  Its variables
    and coordinates are those a run of ``scene`` writes, bit for bit; None when this dataset
    cannot give them (an observable with per-particle data, whose file is apart, or a sample
    dimension laid out otherwise).  Attributes: those of the longer run, but the scene, steps
    and wall time of this one, ``n_builds`` = -1 (not known: the longer run counted its own),
    and ``cut_from_task`` / ``cut_from_wall_time`` naming the source."""
    samples, n_steps = plan
    kind = kinds.of(scene)
    if any(kind.catalogue[o].layout == PER_PARTICLE for o in samples):
        return None
    dims = _sample_dims(kind, kind.sample_dim(scene), samples)
    names, lengths = [], {}
    for obs, steps in samples.items():
        dim = dims[obs]
        if lengths.setdefault(dim, steps.size) != steps.size:
            return None
        for v in kind.catalogue[obs].variables:
            if v.name not in long_ds.data_vars or long_ds[v.name].dims[:1] != (dim,):
                return None
            names.append(v.name)
    if any(long_ds.sizes[d] < n for d, n in lengths.items()):
        return None
    out = long_ds[names].isel({d: slice(0, n) for d, n in lengths.items()})
    for var in out.variables.values():
        var.encoding = {}  # the file's (chunk sizes of the longer run, ...): written afresh
    drop = ("task_hash", "complete", "has_particles", "title")
    attrs = {k: v for k, v in long_ds.attrs.items() if k not in drop}
    attrs.update({"scene_json": json.dumps(scene.to_dict(), sort_keys=True), "n_steps": int(n_steps),
                  "n_builds": -1, "resumed_from_step": 0, "cut_from_task": str(long_ds.attrs.get("task_hash", "")),
                  "cut_from_wall_time": float(long_ds.attrs.get("wall_time", np.nan))})
    out.attrs = attrs
    return out


def assemble(study, task_datasets, status, provenance):
    """One dataset for a study: sweep dimensions first, NaN where a task is missing.

    ``task_datasets``: {task hash: dataset}; ``status``: {task hash: :class:`TaskState`} (a task
    not in it is missing).  Returns the dataset (never mixing in anything silently: the
    ``task_status`` variable says which points hold data)."""
    merged = _merge_tasks(study, task_datasets)
    st = np.full(study.shape, TaskState.MISSING, dtype=np.int8)
    for t in study.tasks:
        st[t.index] = status.get(t.hash, TaskState.MISSING)
    merged = merged.assign(_task_variables(study, task_datasets, st))
    for name, (dim, values) in study.extra_coords.items():
        merged = merged.assign_coords({name: (dim, values)})
    _label_axes(study, merged)
    merged.attrs = dict(provenance)
    merged.attrs["Conventions"] = "CF-1.8"
    merged.attrs["n_tasks"] = len(study.tasks)
    merged.attrs["n_done"] = int((st == TaskState.DONE).sum())
    merged.attrs["n_failed"] = int((st == TaskState.FAILED).sum())
    merged.attrs["complete"] = int(np.isin(st, (TaskState.DONE, TaskState.NOT_NEEDED)).all())
    return merged


def _merge_tasks(study, task_datasets):
    """The tasks' variables along the sweep dimensions (NaN where a task has no data)."""
    dims = study.dims
    parts, aux = [], set()
    for t in study.tasks:
        ds = task_datasets.get(t.hash)
        if ds is None:
            continue
        # non-index coordinates (time along strain, ...) differ between tasks: give them the sweep dims too
        names = [c for c in ds.coords if c not in ds.dims]
        aux.update(names)
        ds = ds.reset_coords(names)
        ds = ds.assign_coords({d: np.arange(n) for d, n in ds.sizes.items() if d not in ds.coords})
        ds.attrs = {}
        parts.append(ds.expand_dims({d: [t.coords[d]] for d, _ in dims}))
    if parts:
        merged = xr.merge(parts, join="outer", compat="no_conflicts", combine_attrs="drop_conflicts",
                          fill_value=np.nan)
        merged = merged.reindex({d: values for d, values in dims}).set_coords(sorted(aux))
    else:
        merged = xr.Dataset(coords={d: values for d, values in dims})
    return merged.transpose(*[d for d, _ in dims], ...) if dims else merged


def _task_variables(study, task_datasets, st):
    """{name: Variable} of what the pipeline knows of each task: status, wall time, steps, box,
    its hash, its packing's and where it was cut from."""
    shape = study.shape
    wall, steps, box = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape + (2,), np.nan)
    core = np.full(shape, np.nan)
    hashes, packings, sources = (np.full(shape, "", dtype=object) for _ in range(3))
    for t in study.tasks:
        hashes[t.index] = t.hash
        packings[t.index] = t.packing_hash or ""
        ds = task_datasets.get(t.hash)
        if ds is not None:
            sources[t.index] = str(ds.attrs.get("cut_from_task", ""))
            wall[t.index] = ds.attrs.get("wall_time", np.nan)
            core[t.index] = ds.attrs.get("core_time", wall[t.index])
            steps[t.index] = ds.attrs.get("n_steps", np.nan)
            box[t.index] = (ds.attrs.get("box_x", np.nan), ds.attrs.get("box_y", np.nan))
    dims = [d for d, _ in study.dims]
    return {
        "task_status": xr.Variable(dims, st, {"units": "1", "long_name": "task status", "flag_values": FLAG_VALUES,
                                              "flag_meanings": FLAG_MEANINGS}),
        "wall_time": xr.Variable(dims, wall, {"units": "s", "long_name": "wall-clock time of the task"}),
        "core_time": xr.Variable(dims, core, {"units": "s", "long_name": "core time of the task (wall time x threads)"}),
        "n_steps": xr.Variable(dims, steps, {"units": "1", "long_name": "integration steps of the task"}),
        "box_x": xr.Variable(dims, box[..., 0], {"units": "length", "long_name": "box width L_x"}),
        "box_y": xr.Variable(dims, box[..., 1], {"units": "length", "long_name": "box height L_y"}),
        "task_hash": xr.Variable(dims, hashes.astype(str), {"long_name": "task identifier (scene hash)"}),
        "packing_hash": xr.Variable(dims, packings.astype(str), {
            "long_name": "identifier of the packing the task started from (equal: the same packing; empty: none)"}),
        "cut_from_task": xr.Variable(dims, sources.astype(str), {
            "long_name": "the stored longer run this task was cut from (empty: computed); its wall_time is the cut's"}),
    }


def _label_axes(study, merged):
    """``units`` and ``long_name`` of the sweep coordinates, from the kind's axis declarations."""
    axis_units = {name: (units, long_name) for name, (_, units, long_name) in kinds.get(study.kind).axes.items()}
    axis_units["case"] = ("1", "case index")
    for d in [d for d, _ in study.dims] + list(study.extra_coords):
        if d in merged.coords:
            u, ln = axis_units.get(d, ("1", d.replace("_", " ")))
            merged[d].attrs.setdefault("units", u)
            merged[d].attrs.setdefault("long_name", ln)
