"""Simulate: assemble a scene's effects and run it, recording only the declared observables.

``run(scene)`` prepares the packing (or takes a given one), then alternates jitted
``advance`` calls (many steps each, no Python per step) with the observables due at that step.
The sample steps are fixed by the scene alone, so a run is the same whatever is observed, and a
checkpoint holds the complete dynamical state (positions, velocities, step and the neighbour
list), so a continued run is bitwise identical to an uninterrupted one.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import integrate, observe
from .errors import InstabilityError
from .partition import CROSS, FULL, NeighborList
from .packing import Packing, prepare
from .space import strain_and_rate, wrapped_offset
from .stability import dt_bound

PROTO = {"steady": 0, "cyclic": 1}


class Simulation:
    """The arrays of one run and the assembled kernels.  Python glue only; no physics here."""

    def __init__(self, scene, packing):
        self.scene = scene
        self.packing = packing
        self.pos = packing.pos.copy()
        self.vel = np.zeros_like(self.pos)
        self.force = np.zeros_like(self.pos)
        self.rad = packing.rad
        self.Lx, self.Ly = packing.box
        self.step = 0
        self.n_builds = 0  # full neighbour-list rebuilds
        self.n_cross_builds = 0  # rebuilds of the sliding-plane part alone
        ch = scene.chains
        bonds = packing.bonds()
        self.bi, self.bj, self.brest = bonds if bonds is not None else (None, None, None)
        self.kb = ch.stiffness * scene.contact_stiffness
        excl = packing.exclusions() if (bonds is not None and not ch.bonded_contacts) else None
        self.excl_prev, self.excl_next = excl if excl is not None else (None, None)
        self.r_max = float(self.rad.max())
        self.nl = NeighborList(packing.n, self.Lx, self.Ly, self.r_max, scene.numerics.skin,
                               plane_rows=scene.numerics.plane_rows)
        p = scene.protocol
        self.proto = (PROTO[p.kind], p.rate, p.amplitude)
        self.vmax = scene.numerics.max_speed * max(p.rate * self.Ly, 1.0)

    # -- time ---------------------------------------------------------------------------------
    def strain_at(self, step):
        return strain_and_rate(step * self.scene.numerics.dt, *self.proto)[0]

    def offset_at(self, step):
        return wrapped_offset(self.strain_at(step), self.Lx, self.Ly)

    # -- the neighbour list -------------------------------------------------------------------
    def ensure_list(self):
        """Build the neighbour list if there is none (it is kept valid by ``advance``)."""
        nl = self.nl
        if nl.npairs < 0:
            s = self.strain_at(self.step)
            nl.refresh(self.pos, self.rad, self.Lx, self.Ly, wrapped_offset(s, self.Lx, self.Ly), s,
                       self.excl_prev, self.excl_next, FULL)
            self.n_builds += 1

    # -- stepping -----------------------------------------------------------------------------
    def advance(self, nsteps):
        s, num, nl = self.scene, self.scene.numerics, self.nl
        while nsteps > 0:
            status, done, need, full, cross, retry = integrate.advance(
                self.pos, self.vel, self.force, self.rad, self.step, nsteps, num.dt, s.mass, s.damping,
                s.contact_stiffness, self.Lx, self.Ly, *self.proto, s.drive == "affine",
                nl.skin, self.r_max, nl.ncx, nl.ncy, nl.head, nl.nxt, nl.zone, nl.pi, nl.pj, nl.counts,
                nl.ref_pos, nl.ref_row, nl.ref_strain, nl.cref_pos, nl.cref_row, nl.cref_strain,
                nl.row_sum, nl.row_cnt, nl.row_dev, nl.disp, nl.margin,
                self.bi, self.bj, self.brest, self.kb, self.excl_prev, self.excl_next,
                1.0 - num.max_overlap, self.vmax, nl.plane_rows)
            self.step += done
            nsteps -= done
            self.n_builds += full
            self.n_cross_builds += cross
            if status == integrate.LIST_FULL:
                # grow, then redo the rebuild that did not fit, at the same state
                nl.grow(need)
                st = self.strain_at(self.step)
                what = nl.refresh(self.pos, self.rad, self.Lx, self.Ly, wrapped_offset(st, self.Lx, self.Ly), st,
                                  self.excl_prev, self.excl_next, retry)
                self.n_builds += what == FULL
                self.n_cross_builds += what == CROSS
                continue
            if status != integrate.OK:
                bound = dt_bound(s)
                raise InstabilityError(integrate.STATUS_TEXT[status], self.step, self.strain_at(self.step),
                                       num.dt, min(num.dt / 2, num.dt_safety * bound / 2))

    def forces(self):
        """Total force on every particle at the current state (for tests and analysis)."""
        self.ensure_list()
        nl = self.nl
        integrate.compute_forces(self.pos, self.rad, nl.pi, nl.pj, nl.npairs, self.Lx, self.Ly,
                                 self.offset_at(self.step), self.scene.contact_stiffness,
                                 self.bi, self.bj, self.brest, self.kb, self.force)
        return self.force.copy()

    # -- checkpoints ----------------------------------------------------------------------------
    def state(self):
        st = {"pos": self.pos.copy(), "vel": self.vel.copy(), "step": np.array(self.step),
              "n_builds": np.array(self.n_builds), "n_cross_builds": np.array(self.n_cross_builds)}
        st.update(self.nl.state())
        return st

    def restore(self, st):
        self.pos[:] = st["pos"]
        self.vel[:] = st["vel"]
        self.step = int(st["step"])
        self.n_builds = int(st["n_builds"])
        self.n_cross_builds = int(st["n_cross_builds"])
        self.nl.restore(st)


# -- observables -------------------------------------------------------------------------------


def _measure(name, sim, spec, shared=None):
    """One sample of observable ``name`` at the current state: {var: array}.  ``shared`` (a
    dict, one per sample step) lets observables that need the same sum -- the virial of
    sigma_xy and pressure -- compute it once."""
    shared = {} if shared is None else shared
    s = sim.scene
    nl = sim.nl
    off = sim.offset_at(sim.step)
    A = sim.Lx * sim.Ly
    args = (sim.pos, sim.rad, nl.pi, nl.pj, nl.npairs, sim.Lx, sim.Ly, off, s.contact_stiffness,
            sim.bi, sim.bj, sim.brest, sim.kb)
    if name in ("sigma_xy", "pressure") and "virial" not in shared:
        shared["virial"] = observe.virial(*args)
    if name == "sigma_xy":
        wxx, wyy, wxy, wyx = shared["virial"]
        sxy = -wxy / A
        if spec.kinetic:
            sxy -= observe.kinetic(sim.vel, s.mass)[1] / A
        return {"sigma_xy": np.array(sxy)}
    if name == "pressure":
        wxx, wyy, wxy, wyx = shared["virial"]
        return {"pressure": np.array((wxx + wyy) / (2.0 * A))}
    if name == "energy":
        return {"potential_energy": np.array(observe.potential_energy(*args)),
                "kinetic_energy": np.array(observe.kinetic(sim.vel, s.mass)[0])}
    if name == "velocity_profile":
        out = np.empty(spec.bins)
        observe.velocity_profile(sim.pos, sim.vel, sim.Ly, spec.bins, out)
        return {"v_x": out}
    pk = sim.packing
    if name == "f_perp":
        out = np.empty(pk.chain_start.size)
        observe.chain_orientation(sim.pos, pk.chain_start, pk.chain_len, sim.Lx, sim.Ly, off, out)
        return {"f_perp": out}
    if name == "chain_com":
        ox = np.empty(pk.chain_start.size)
        oy = np.empty(pk.chain_start.size)
        observe.chain_centre(sim.pos, pk.chain_start, pk.chain_len, sim.Lx, sim.Ly, off, ox, oy)
        return {"chain_x": ox, "chain_y": oy}
    if name == "snapshot":
        return {"x": sim.pos[:, 0].copy(), "y": sim.pos[:, 1].copy(),
                "vx": sim.vel[:, 0].copy(), "vy": sim.vel[:, 1].copy()}
    raise KeyError(name)


def sample_plan(spec, extent, per_step):
    """Steps at which a sampling ``spec`` records, and the nominal values (strain or time) they
    stand for.  Each nominal value is taken at the nearest step (within half a step); the
    nominal values are what datasets are indexed by, so runs at different rates share one grid."""
    total = int(round(extent / per_step))
    values = [float(v) for v in spec.at]
    if spec.every > 0:
        k = int(math.floor(extent / spec.every + 1e-9))
        values += [i * spec.every for i in range(k + 1)]
    steps, marks = [], []
    for v in sorted(set(round(v, 12) for v in values if v <= extent + 1e-12)):
        st = min(int(round(v / per_step)), total)
        if not steps or st != steps[-1]:
            steps.append(st)
            marks.append(v)
    return np.array(steps, dtype=np.int64), np.array(marks, dtype=np.float64)


def schedule(scene):
    """{observable: (sample steps, nominal strain-path values)} and the number of steps."""
    p, dt = scene.protocol, scene.numerics.dt
    per_step = p.rate * dt  # strain path per step
    total = int(round(p.strain_path / per_step))
    out = {name: sample_plan(spec, p.strain_path, per_step)
           for name, spec in scene.observables.active(scene.chains.active).items()}
    return out, total


@dataclass
class Result:
    """What a run recorded.

    ``samples[obs]`` gives, for each observable, the sample grid: ``step``, ``time`` (of that
    step), and the nominal ``strain_path`` (accumulated |strain|) and signed ``strain`` it was
    requested at (the step is the nearest one, within half a step).  ``data[var]`` is an array
    of shape (samples, *extra dims) with ``meta[var] = (observable, dims, units, long_name)``.
    Attribute access (``result.sigma_xy``, ``result.strain``) is a shortcut.
    """

    scene: object
    samples: dict
    data: dict
    meta: dict
    n_steps: int
    wall_time: float
    n_builds: int
    box: tuple
    extra_coords: dict = field(default_factory=dict)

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


def run(scene, packing=None, checkpoint=None, on_checkpoint=None, checkpoint_every=None):
    """Run ``scene`` and return a :class:`Result`.

    scene             a :class:`~engine.scene.Scene` or a :class:`~engine.pulled.PulledChainScene`.
    packing           a prepared :class:`~engine.packing.Packing` (default: prepared here).
    checkpoint        a dict from ``on_checkpoint`` to continue from.
    on_checkpoint     called with a dict of arrays at every ``checkpoint_every`` strain units.
    """
    if scene.kind == "pulled_chain":
        from .pulled import run_pulled

        return run_pulled(scene, checkpoint=checkpoint, on_checkpoint=on_checkpoint,
                          checkpoint_every=checkpoint_every)
    t0 = time.perf_counter()
    if packing is None:
        packing = prepare(scene)
    sim = Simulation(scene, packing)
    plan, total = schedule(scene)
    sched = {name: steps for name, (steps, _) in plan.items()}
    per_step = scene.protocol.rate * scene.numerics.dt
    ckpt_steps = set()
    if checkpoint_every:
        k = max(1, int(round(checkpoint_every / per_step)))
        ckpt_steps = set(range(k, total, k))
    records = {name: {} for name in sched}
    done = {name: 0 for name in sched}
    if checkpoint is not None:
        sim.restore(checkpoint)
        for name in sched:
            done[name] = int(checkpoint.get(f"n_{name}", 0))
            for var in observe.CATALOGUE[name]:
                key = f"rec_{var}"
                if key in checkpoint:
                    records[name][var] = list(np.asarray(checkpoint[key]))
    events = sorted(set().union(*[set(v.tolist()) for v in sched.values()], ckpt_steps, {total}))
    for e in events:
        if e < sim.step:
            continue
        sim.advance(e - sim.step)
        sim.ensure_list()
        shared = {}
        for name, steps in sched.items():
            if done[name] < len(steps) and steps[done[name]] == e:
                for var, val in _measure(name, sim, getattr(scene.observables, name), shared).items():
                    records[name].setdefault(var, []).append(val)
                done[name] += 1
        if e in ckpt_steps and on_checkpoint is not None:
            st = sim.state()
            for name in sched:
                st[f"n_{name}"] = np.array(done[name])
                for var, vals in records[name].items():
                    st[f"rec_{var}"] = np.array(vals)
            on_checkpoint(st)
    return _result(scene, sim, plan, records, total, time.perf_counter() - t0)


def _result(scene, sim, plan, records, total, wall):
    dt = scene.numerics.dt
    samples, data, meta = {}, {}, {}
    p = scene.protocol
    for name, (steps, marks) in plan.items():
        t = steps * dt
        signed = (marks if p.kind == "steady" else
                  np.array([strain_and_rate(m / p.rate, PROTO[p.kind], p.rate, p.amplitude)[0] for m in marks]))
        samples[name] = {"step": steps, "time": t, "strain": signed, "strain_path": marks}
        for var, (units, long_name, dims) in observe.CATALOGUE[name].items():
            vals = records[name].get(var, [])
            data[var] = np.array(vals, dtype=np.float64)
            meta[var] = (name, dims, units, long_name)
    extra = {"particle_radius": sim.rad.copy()}
    if sim.packing.chain_start.size:
        extra["chain_start"] = sim.packing.chain_start.copy()
        extra["chain_len"] = sim.packing.chain_len.copy()
    if "velocity_profile" in plan:
        bins = scene.observables.velocity_profile.bins
        extra["y"] = (np.arange(bins) + 0.5) * sim.Ly / bins
    return Result(scene=scene, samples=samples, data=data, meta=meta, n_steps=total, wall_time=wall,
                  n_builds=sim.n_builds, box=(sim.Lx, sim.Ly), extra_coords=extra)
