"""Simulate: the one driver of every scene kind -- sample plan, event loop, checkpoints.

``run(scene)`` builds the scene kind's model (:mod:`engine.kinds`), plans the sample steps of the
observables the scene declares, and alternates ``model.advance(n)`` (many jitted steps, no
Python per step) with the observables due at that step.  The sample steps are fixed by the
scene alone, so a run is the same whatever is observed, and a checkpoint holds the complete
dynamical state, so a continued run is bitwise identical to an uninterrupted one.

A model provides:
    scene, step          the scene, and the current step
    extent, per_step     the run's length and one step, in sample units (strain or time)
    features()           names of its declared force terms (what observables may need)
    advance(nsteps)      step on (raising :class:`~engine.errors.InstabilityError` on a blow-up)
    ready()              make the state measurable (e.g. a valid neighbour list)
    state(), restore(d)  a checkpoint as a dict of arrays, and back
    grid(steps, marks)   {"step", "time", "strain", "strain_path"} arrays of a sample grid
    summary()            {"n_builds", "box", and optionally "particle_fields"} for the
                         :class:`Result` (coordinates of extra dimensions come from the observables)
"""

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import kinds
from .threads import check as check_threads


def _identity(v):
    return v


def _step(v, per_step, clock):
    """The step nearest the sample value ``v``."""
    return int(round((clock or _identity)(v) / per_step))


def sample_plan(spec, extent, per_step, clock=None):
    """Steps at which a sampling ``spec`` records, and the nominal values (strain or time) they
    stand for.  Each nominal value is taken at the nearest step (within half a step); the
    nominal values are what datasets are indexed by, so runs at different rates share one grid.
    ``clock``: the kind's map from a sample value to the run's progress in ``per_step`` units
    (:attr:`engine.kinds.SceneKind.clock`; None: the value itself)."""
    total = _step(extent, per_step, clock)
    values = [float(v) for v in spec.at]
    if spec.every > 0:
        k = int(math.floor(extent / spec.every + 1e-9))
        values += [i * spec.every for i in range(k + 1)]
    steps, marks = [], []
    for v in sorted(set(round(v, 12) for v in values if v <= extent + 1e-12)):
        st = min(_step(v, per_step, clock), total)
        if not steps or st != steps[-1]:
            steps.append(st)
            marks.append(v)
    return np.array(steps, dtype=np.int64), np.array(marks, dtype=np.float64)


def schedule(scene, model):
    """{observable: (sample steps, nominal values)} of what ``scene`` records, and the number
    of steps of the run."""
    return _plan(scene, model.extent, model.per_step, model.features())


def _clock(scene):
    kind = kinds.of(scene)
    return kind.clock(scene) if kind.clock is not None else None


def _plan(scene, extent, per_step, features):
    clock = _clock(scene)
    out = {name: sample_plan(spec, extent, per_step, clock) for name, spec in scene.observables.active(features).items()}
    total = _step(extent, per_step, clock)
    return out, total


def _settings(spec):
    """A sampling without its times (``every``, ``at``): what it measures (``kinetic``, ``bins``)."""
    return type(spec), {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)
                        if f.name not in ("every", "at")}


def prefix_samples(short, long):
    """({observable: sample steps}, number of steps) of ``short`` when its run is, bit for bit,
    the first part of ``long``'s, else None.  That holds when both are of a kind that declares its
    trajectory (:attr:`engine.kinds.SceneKind.trajectory`), with equal keys (every field but the
    run's length and its observables) and steps, ``short`` ends no later, and each observable
    of ``short`` is one of ``long``'s with the same settings (``kinetic``, ``bins``), recorded at
    the same first steps and nominal values.  The dynamics never depend on what is observed or
    on the final strain (the driver only stops there), so the first samples of ``long`` are then
    ``short``'s record; ``tests/engine/test_simulate.py`` checks it on every observable."""
    ks, kl = kinds.of(short), kinds.of(long)
    if ks is not kl or ks.trajectory is None:
        return None
    key_s, step_s, feat_s = ks.trajectory(short)
    key_l, step_l, feat_l = kl.trajectory(long)
    if key_s != key_l or step_s != step_l or ks.extent(short) > kl.extent(long):
        return None
    plan_s, total = _plan(short, ks.extent(short), step_s, feat_s)
    plan_l, _ = _plan(long, kl.extent(long), step_l, feat_l)
    samples = {}
    for name, (steps, marks) in plan_s.items():
        if name not in plan_l:
            return None
        if _settings(getattr(short.observables, name)) != _settings(getattr(long.observables, name)):
            return None
        lsteps, lmarks = plan_l[name]
        n = steps.size
        if n > lsteps.size or not (np.array_equal(steps, lsteps[:n]) and np.array_equal(marks, lmarks[:n])):
            return None
        samples[name] = steps
    return samples, total


@dataclass
class Result:
    """What a run recorded.

    ``samples[obs]`` gives, for each observable, the sample grid: ``step``, ``time`` (of that
    step), and the nominal ``strain_path`` (accumulated |strain|) and signed ``strain`` it was
    requested at (the step is the nearest one, within half a step); for the pulled chain these
    two hold the driven bead's displacement.  ``data[var]`` is an array of shape
    (samples, *extra dims) with ``meta[var] = (observable, dims, units, long_name, symbol)``.
    ``core_time`` is the wall time weighted by the threads each stretch ran on (core-seconds): a
    stretch is the steps between two events and what is done at its end (the samples, a
    checkpoint), so a one-thread run's core time is its wall time.
    ``coords[dim] = (values, units, long_name)`` labels extra dimensions that have values (the
    profile's ``y``); ``particle_fields[name] = (values, units, long_name)`` are per-particle
    constants (radius, chain id) for the per-particle file.  Attribute access
    (``result.sigma_xy``, ``result.strain``) is a shortcut.
    """

    scene: object
    samples: dict
    data: dict
    meta: dict
    n_steps: int
    wall_time: float
    n_builds: int
    box: tuple
    coords: dict = field(default_factory=dict)
    particle_fields: dict = field(default_factory=dict)
    core_time: float = float("nan")  # seconds x threads, summed over the stretches of the run

    def __getattr__(self, name):
        data = self.__dict__.get("data", {})
        if name in data:
            return data[name]
        if name in ("strain", "time", "strain_path", "step"):
            first = next(iter(self.samples.values()))
            return first[name]
        raise AttributeError(name)

    def grid(self, var):
        """The sample grid of variable ``var``."""
        return self.samples[self.meta[var][0]]


def run(scene, packing=None, checkpoint=None, on_checkpoint=None, checkpoint_every=None, threads=1):
    """Run a scene of any registered kind and return a :class:`Result`.

    packing           a prepared packing (default: prepared here, if the kind prepares one).
    threads           threads the time loop shares (:mod:`engine.threads`); the result is the same,
                      bit for bit, for every count, so a checkpoint may continue on another.  Or a
                      callable returning the count, asked before each stretch of steps between
                      samples (a scheduler giving a task more cores as others finish).
    checkpoint        a dict from ``on_checkpoint`` to continue from.
    on_checkpoint     called with a dict of arrays every ``checkpoint_every`` sample units
                      (strain, or time for the pulled chain).
    """
    t0 = time.perf_counter()
    kind = kinds.of(scene)
    share = threads if callable(threads) else (lambda: threads)
    model = kind.model(scene, packing, threads=check_threads(share()))
    core_time = (time.perf_counter() - t0) * model.threads
    catalogue = kind.catalogue
    plan, total = schedule(scene, model)
    sched = {name: steps for name, (steps, _) in plan.items()}
    ckpt_steps = set()
    if checkpoint_every:
        k = max(1, int(round(checkpoint_every / model.per_step)))
        ckpt_steps = set(range(k, total, k))
    records = {name: {} for name in sched}
    done = {name: 0 for name in sched}
    if checkpoint is not None:
        model.restore(checkpoint)
        for name in sched:
            done[name] = int(checkpoint.get(f"n_{name}", 0))
            for var in catalogue[name].variables:
                key = f"rec_{var.name}"
                if key in checkpoint:
                    records[name][var.name] = list(np.asarray(checkpoint[key]))
    events = sorted(set().union(*[set(v.tolist()) for v in sched.values()], ckpt_steps, {total}))
    for e in events:
        if e < model.step:
            continue
        model.threads = check_threads(share())
        t1 = time.perf_counter()
        model.advance(e - model.step)
        model.ready()
        shared = {}
        for name, steps in sched.items():
            if done[name] < len(steps) and steps[done[name]] == e:
                spec = getattr(scene.observables, name)
                for var, val in catalogue[name].measure(model, spec, shared).items():
                    records[name].setdefault(var, []).append(val)
                done[name] += 1
        if e in ckpt_steps and on_checkpoint is not None:
            st = model.state()
            for name in sched:
                st[f"n_{name}"] = np.array(done[name])
                for var, vals in records[name].items():
                    st[f"rec_{var}"] = np.array(vals)
            on_checkpoint(st)
        # the whole stretch: its steps, the samples measured and the checkpoint written at its
        # end (the task holds its threads throughout; measuring alone left out ~10 % of a run
        # that samples every 0.01 strain, and most of the pulled chain's)
        core_time += (time.perf_counter() - t1) * model.threads
    samples, data, meta, coords = {}, {}, {}, {}
    for name, (steps, marks) in plan.items():
        obs = catalogue[name]
        samples[name] = model.grid(steps, marks)
        for v in obs.variables:
            data[v.name] = np.array(records[name].get(v.name, []), dtype=np.float64)
            meta[v.name] = (name, v.dims, v.units, v.long_name, v.symbol)
        if obs.coords is not None:
            coords.update(obs.coords(model, getattr(scene.observables, name)))
    info = model.summary()
    return Result(scene=scene, samples=samples, data=data, meta=meta, n_steps=total,
                  wall_time=time.perf_counter() - t0, n_builds=info["n_builds"], box=info["box"], coords=coords,
                  particle_fields=info.get("particle_fields", {}), core_time=core_time)
