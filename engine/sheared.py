"""The sheared-packing scene kind: its model (the arrays of one run, the assembled force terms
and the neighbour list) and its registration.

:class:`ShearedPacking` is Python glue only: the physics is in the force terms
(:mod:`engine.terms`), the integrator (:mod:`engine.integrate`) and the observables
(:mod:`engine.observe`).  It assembles exactly the terms the scene declares, so a scene without
chains never compiles or runs bond code.
"""

import collections
import dataclasses

import numpy as np

from . import kinds, terms
from .errors import InstabilityError, SceneError
from .integrate import Drive, Particles, time_loop, time_loop_threaded
from .observe import SHEARED
from .packing import PREPARATION, Packing, check_placement, neighbor_list, prepare
from .partition import CROSS, FULL
from .scene import Protocol, Relax, Scene
from .space import strain_and_rate, wrapped_offset
from .stability import check_scene, check_start, dt_bound, omega_max
from .status import LIST_FULL, OK, TEXT, Status
from .threads import using
from .topology import Topology

PROTOCOLS = {"steady": 0, "cyclic": 1}


class ShearedPacking:
    """The state of one sheared-packing run.  Arrays in simulation units (see ``engine.scene``)."""

    def __init__(self, scene, packing=None, threads=1):
        self.scene = scene
        self.threads = threads  # the time loop's threads (engine.threads): the same bits on any number
        self.packing = packing = packing if packing is not None else prepare(scene, threads)
        self.pos = packing.pos.copy()
        self.vel = np.zeros_like(self.pos)
        self.force = np.zeros_like(self.pos)
        self.rad = packing.rad
        self.Lx, self.Ly = packing.box
        self.step = 0
        self.n_builds = 0  # full neighbour-list rebuilds
        self.n_cross_builds = 0  # rebuilds of the sliding-plane part alone
        self.topology = Topology.of(packing, scene)
        self.terms, self.params = terms.assemble(scene, self.topology)
        self.pair, self.others = terms.split(self.terms, self.params)
        self.nl = neighbor_list(scene, self.rad, self.Lx, self.Ly, self.topology)
        p = scene.protocol
        self.particles = Particles(self.pos, self.vel, self.force, self.rad)
        self.drive = Drive(float(scene.numerics.dt), float(scene.mass), float(scene.damping), float(self.Lx),
                           float(self.Ly), PROTOCOLS[p.kind], float(p.rate), float(p.amplitude),
                           scene.drive == "affine", scene.numerics.max_speed * max(p.rate * self.Ly, 1.0),
                           float(p.ramp_time))
        self.extent = p.strain_path
        self.per_step = p.rate * scene.numerics.dt

    def features(self):
        return {t.name for t in self.terms}

    # -- time ---------------------------------------------------------------------------------
    def strain_at(self, step):
        d = self.drive
        return strain_and_rate(step * d.dt, d.protocol, d.rate, d.amplitude, d.ramp)[0]

    def offset_at(self, step):
        return wrapped_offset(self.strain_at(step), self.Lx, self.Ly)

    def offset(self):
        """The Lees-Edwards offset [length] at the current step."""
        return self.offset_at(self.step)

    def frame(self):
        """The configuration as the force terms see it (the list must be valid: :meth:`ready`),
        the whole list in ``pi[:npairs]``: its bulk part's gaps are closed first
        (:meth:`engine.partition.NeighborList.close_gaps`), here, where every reader of the whole
        list (the observables, a term's energy or virial) takes it."""
        nl = self.nl
        nl.close_gaps()
        return terms.Frame(self.pos, self.rad, self.Lx, self.Ly, self.offset(), nl.pi, nl.pj, nl.pc, nl.npairs)

    # -- the neighbour list -------------------------------------------------------------------
    def ready(self):
        """Make the configuration ready to measure (every model's protocol, called by the driver
        before observables): here, build the neighbour list if there is none (it is kept valid by
        ``advance``)."""
        if self.nl.npairs < 0:
            s = self.strain_at(self.step)
            self.nl.refresh(self.pos, self.rad, self.Lx, self.Ly, wrapped_offset(s, self.Lx, self.Ly), s, FULL)
            self.n_builds += 1

    # -- stepping -----------------------------------------------------------------------------
    def advance(self, nsteps):
        num, nl = self.scene.numerics, self.nl
        kernel = time_loop if self.threads == 1 else time_loop_threaded
        while nsteps > 0:
            with using(self.threads):
                status, done, need, full, cross, retry = kernel(self.particles, self.drive, nl.t, self.params,
                                                                self.pair, self.others, self.step, nsteps)
            self.step += done
            nsteps -= done
            self.n_builds += full
            self.n_cross_builds += cross
            if status == LIST_FULL:
                # grow, then redo the rebuild that did not fit, at the same state
                nl.grow(need)
                st = self.strain_at(self.step)
                what = nl.refresh(self.pos, self.rad, self.Lx, self.Ly, wrapped_offset(st, self.Lx, self.Ly), st,
                                  retry)
                self.n_builds += what == FULL
                self.n_cross_builds += what == CROSS
                continue
            if status != OK:
                bound = dt_bound(self.scene)
                raise InstabilityError(TEXT[Status(status)], self.step, self.strain_at(self.step),
                                       num.dt, min(num.dt / 2, num.dt_safety * bound / 2))

    def forces(self):
        """Total force on every particle at the current state (for tests and analysis)."""
        self.ready()
        terms.compute_forces(self.params_without_alarms(), self.frame(), self.force)
        return self.force.copy()

    def params_without_alarms(self):
        return terms.assemble(self.scene, self.topology, alarms=False)[1]

    # -- checkpoints ----------------------------------------------------------------------------
    def state(self):
        st = {"pos": self.pos.copy(), "vel": self.vel.copy(), "step": np.array(self.step),
              "n_builds": np.array(self.n_builds), "n_cross_builds": np.array(self.n_cross_builds)}
        st.update(self.nl.state())
        for term, p in zip(self.terms, self.params):
            for key, arr in term.state(p).items():
                st[f"term_{term.name}_{key}"] = arr.copy()
        return st

    def restore(self, st):
        self.pos[:] = st["pos"]
        self.vel[:] = st["vel"]
        self.step = int(st["step"])
        self.n_builds = int(st["n_builds"])
        self.n_cross_builds = int(st["n_cross_builds"])
        self.nl.restore(st)
        for term, p in zip(self.terms, self.params):
            for key, arr in term.state(p).items():
                arr[...] = st[f"term_{term.name}_{key}"]

    # -- what the driver records ------------------------------------------------------------------
    def grid(self, steps, marks):
        p = self.scene.protocol
        d = self.drive
        signed = (marks if p.kind == "steady" else
                  np.array([strain_and_rate(m / p.rate, d.protocol, p.rate, p.amplitude, 0.0)[0] for m in marks]))
        return {"step": steps, "time": steps * d.dt, "strain": signed, "strain_path": marks}

    def summary(self):
        cid = np.full(self.rad.size, -1, dtype=np.int32)
        for c, (s, L) in enumerate(zip(self.topology.chain_start, self.topology.chain_len)):
            cid[s:s + L] = c
        return {"n_builds": self.n_builds, "box": (self.Lx, self.Ly),
                "particle_fields": {"radius": (self.rad.copy(), "length", "disk radius"),
                                    "chain_id": (cid, "1", "chain of the particle (-1: monomer)")}}


def _sample_dim(scene):
    return "strain" if scene.protocol.kind == "steady" else "strain_path"


def _warm_up(scene):
    """A 64-disk scene with the same force terms and the same observables as ``scene``: the chain
    keeps every field of ``scene``'s (so every term it switches on), only shorter, and each
    observable the scene records is sampled at its warm-up cadence.  Observables the scene does
    not record are not compiled (a first run compiles only what its study needs)."""
    ch = scene.chains
    if ch.active:
        ch = dataclasses.replace(ch, count=1, length=6, orientation=90.0, y_center=0.0, placement="helix")
    obs = scene.observables.warm_up()
    return Scene(n_particles=64, chains=ch, protocol=Protocol(rate=0.5, strain=0.01), observables=obs,
                 relax=Relax(max_steps=50, ftol=1e9), numerics=dataclasses.replace(scene.numerics, max_overlap=1.0),
                 drive=scene.drive, contact_stiffness=scene.contact_stiffness, mass=scene.mass)


#: whole-run speeds measured on the development machine (README "Performance"), particle-steps
#: per second: the median over the paper's tasks run two side by side on its two cores
#: (observables and checkpoints included), and FIRE's cost at N = 4096 (seconds); used only for
#: estimates.  FIRE with a chain: 0.85 s since the beads step at the monomers' bound (engine.packing
#: PREPARATION 2; 0.5-0.9 s measured alone, ~5000 -> ~2800 iterations); 1.4 s before
SPEED_NO_CHAIN, SPEED_CHAIN = 29e6, 28e6
PREP_4096_NO_CHAIN, PREP_4096_CHAIN = 0.35, 0.85


def _trajectory(scene):
    """(key, per_step, features): a steady run is the first part of a longer one (the final
    strain only stops the driver), a cyclic run of fewer cycles the first part of more."""
    d = scene.to_dict()
    d.pop("observables", None)
    length = ("strain",) if scene.protocol.kind == "steady" else ("cycles", "strain")  # a cyclic run ignores strain
    d["protocol"] = {k: v for k, v in d["protocol"].items() if k not in length}
    return d, scene.protocol.rate * scene.numerics.dt, scene.features()


def _cost(scene):
    """(particle-steps, run core-seconds, preparation core-seconds) of a scene, estimated."""
    p = scene.protocol
    steps = int(round(p.elapsed(p.strain_path) / (p.rate * scene.numerics.dt)))
    ps = steps * scene.n_particles
    chain = scene.chains.active
    prep = (PREP_4096_CHAIN if chain else PREP_4096_NO_CHAIN) * (scene.n_particles / 4096) ** 1.6
    return ps, ps / (SPEED_CHAIN if chain else SPEED_NO_CHAIN), prep


def _check(scene):
    """The sheared packing's checks that need the algorithms, in order: the time step resolved
    from its fraction of the stability bound, then held against the bound; the number of steps;
    the observables against the declared terms; the chains' placement."""
    if scene.numerics.dt_fraction:  # the bound is computed again by check_scene: only when needed here
        scene.resolve_dt(dt_bound(scene))
    check_scene(scene)
    check_start(scene)
    scene.check_steps()
    scene.observables.check(scene.protocol.strain_path, scene.features(), SceneError)
    check_placement(scene)


kinds.register(kinds.SceneKind(
    name=Scene.kind, scene_class=Scene, model=ShearedPacking, catalogue=SHEARED, sample_dim=_sample_dim,
    axes=collections.ChainMap({  # the kind's own axes, then the registered force terms' (a live view)
        "chain_length": ("chains.length", "1", "beads per chain L"),
        "chain_stiffness": ("chains.stiffness", "1", "bond stiffness k_c (x k_g)"),
        "rate": ("protocol.rate", "1/time", "shear rate"),
        "orientation": ("chains.orientation", "degree", "initial chain angle from the flow"),
        "n_chains": ("chains.count", "1", "number of chains"),
        "chain_position": ("chains.y_center", "1", "chain centre height / Ly"),
        "seed": ("seed", "1", "sample seed"),
        "dt": ("numerics.dt", "time", "time step"),
        "skin": ("numerics.skin", "length", "neighbour-list skin"),
        "n_particles": ("n_particles", "1", "number of disks N"),
        "final_strain": ("protocol.strain", "1", "final strain"),
        "amplitude": ("protocol.amplitude", "1", "cyclic strain amplitude"),
        "damping": ("damping", "mass/time", "damping eta"),
        "ramp": ("protocol.ramp", "1", "strain over which the rate rises from zero"),
    }, terms.AXES),
    warm_up=_warm_up, prepare=prepare, packing_class=Packing, cost=_cost,
    extent=lambda scene: scene.protocol.strain_path, trajectory=_trajectory, check=_check,
    clock=lambda scene: scene.protocol.elapsed,
    features=lambda scene: {t.name for t in terms.declared(scene)}, omega_max=omega_max, preparation=PREPARATION))
