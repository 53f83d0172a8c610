"""Scenes: immutable, validated descriptions of one run.

A scene declares everything a run does -- the particles, the chains, the force terms, the drive,
the protocol, the observables with their cadences, the numerics and the seed -- and nothing the
scene does not declare is ever computed.  Scenes round-trip through plain dicts of builtins
(:meth:`Scene.to_dict`, :meth:`Scene.from_dict`), which is what the pipeline hashes and stores.

Units (simulation units, as in the paper): length in units of the small-disk radius (r = 1.0),
mass in units of the disk mass (m = 1), time such that the contact spring constant is k_g = 300
in force per length.  Strain and strain rate are dimensionless and 1/time.

Every choice the paper leaves open is a field here with a documented default and the reason for
it (see ``docs`` in each field's comment and README "Model choices").
"""

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from . import fields
from . import kinds
from .errors import SceneError
from .fields import require
from .catalogue import Table

#: the largest system and the longest run a scene may declare (beyond them a value is a typo, or
#: a run that would not end: 1e11 steps of N = 4096 are ~6 core-months here)
MAX_PARTICLES = 10_000_000
MAX_STEPS = 10**11

# ----------------------------------------------------------------------------------------------
# Pieces of a scene


@fields.extensible
@dataclass(frozen=True)
class Chains:
    """Flexible chains of bonded disks, placed before the monomers.

    count          number of chains (0: a chain-free packing; no bond code is ever run).
                   Default 1, so that setting ``length`` is enough for the paper's one chain.
    length         beads per chain, L (the paper's chain length, in beads).  Default 0: no
                   chain; so a sweep over chain length can include the chain-free L = 0.
    stiffness      k_c: bonds are springs of constant k_c * k_g (dimensionless multiplier).
                   Default 10: the middle of the paper's Fig. 4 range (2.5 ... 20); the paper does
                   not give the value used for Figs. 1-3.
    bead_radius    radius of a chain bead.  Default 1.0, the small disk: then a chain of L = W
                   beads (W = sqrt(N)) spans the box height 2W almost exactly at phi = 1.1624,
                   which is how the paper's "L = W" reads.  Beads of the small radius count
                   against the small-disk half, so the box is the same for every L.
    orientation    angle of the chain from the flow direction x, degrees.  90 = perpendicular
                   to the shear (the paper's case), 0 = aligned with the flow.
    y_center       height of the chain centre as a fraction of the box height.  Default 0.0:
                   on the sliding (Lees-Edwards) plane, so the chain crosses the boundary where
                   the shear band forms and the band must stretch it; this is the placement
                   that gives the paper's overshoot.  0.5 centres it in the box (its free ends
                   then meet at the sliding plane and it barely changes the stress).
    placement      how a chain too long to lie straight in the box is laid.  "helix"
                   (default): straight on the torus, each wrap around y shifted by
                   ``wrap_spacing``; the chain is taut from the start and gives the paper's
                   ~10x peak at L = 2W (with a near-linear rise).  "zigzag": straight runs of
                   ``zigzag_run`` beads alternating +-alpha from the chain's axis, spanning the box
                   height once (cos alpha = span / contour); the chain starts with slack, which
                   shear takes up (a convex rise, a lower peak).  Only for perpendicular chains
                   (orientation 90), and only while cos alpha >= 0.495 (an apex's second
                   neighbours stay a bead diameter apart): up to L ~ 2W.
    wrap_spacing   helix: each wrap around y is shifted by this distance in x (length units).
                   Default 8.0 (four bead diameters): room for about two monomers between
                   wraps, and the chain stays within 4 degrees of perpendicular.
    zigzag_run     zigzag: beads per straight run (default 8: teeth about 14 wide at L = 2W).
    bonded_contacts  whether directly bonded beads also feel the contact force.  Default false:
                   the paper says chain beads have the contact force with the "surrounding"
                   disks plus the bond force with their chain neighbours; with false the bond
                   is a symmetric harmonic spring of constant k_c k_g about r_i + r_k.

    Further fields are declared by the force terms that read them (``engine.terms``: each term
    owns its fields, their checks and docs): ``bending`` (:mod:`engine.terms.bending`) and
    ``break_strain`` (:mod:`engine.terms.breaking`), listed below when the terms are loaded.
    """

    count: int = field(default=1, metadata=fields.PACKING)
    length: int = field(default=0, metadata=fields.PACKING)
    stiffness: float = field(default=10.0, metadata=fields.PACKING)
    bead_radius: float = field(default=1.0, metadata=fields.PACKING)
    orientation: float = field(default=90.0, metadata=fields.PACKING)
    y_center: float = field(default=0.0, metadata=fields.PACKING)
    wrap_spacing: float = field(default=8.0, metadata=fields.PACKING)
    bonded_contacts: bool = field(default=False, metadata=fields.PACKING)
    placement: str = field(default="helix", metadata=fields.PACKING_ADDITIVE)
    zigzag_run: int = field(default=8, metadata=fields.PACKING_ADDITIVE)
    declared_values: tuple = field(default=(), metadata=fields.DECLARED, repr=False)

    def __post_init__(self):
        require(self.count >= 0, "count", self.count, "must be >= 0", "use 0 for a chain-free packing")
        require(self.length >= 0, "length", self.length, "must be >= 0", "give the number of beads per chain")
        require(self.length != 1, "length", self.length, "a chain needs at least 2 beads",
                "set length >= 2, or length = 0 (or count = 0) for no chain")
        require(self.stiffness > 0, "stiffness", self.stiffness, "must be > 0", "the paper uses 2.5 ... 20")
        require(self.bead_radius > 0, "bead_radius", self.bead_radius, "must be > 0", "use 1.0 (small disk)")
        require(0.0 <= self.y_center < 1.0, "y_center", self.y_center, "must be in [0, 1)",
                "0.0 puts the chain on the sliding plane, 0.5 in the box centre")
        require(self.wrap_spacing > 0, "wrap_spacing", self.wrap_spacing, "must be > 0", "use e.g. 8.0")
        require(self.placement in ("helix", "zigzag"), "placement", self.placement, "unknown placement",
                'use "helix" (default) or "zigzag"')
        require(self.zigzag_run >= 2, "zigzag_run", self.zigzag_run, "a run needs at least 2 beads", "use e.g. 8")
        require(self.placement == "helix" or self.orientation == 90.0, "placement", self.placement,
                f"a zigzag is laid only for a perpendicular chain (orientation is {self.orientation})",
                'use orientation = 90, or placement = "helix"')
        fields.check_declared(self)

    @property
    def active(self):
        return self.count > 0 and self.length >= 2


@dataclass(frozen=True)
class Relax:
    """FIRE energy minimisation used to prepare the packing (chain held fixed, then all free).

    The paper "compresses" to phi = 1.1624 without saying how; we quench: disks are placed
    uniformly at random in the final box and the overlaps are relaxed by FIRE (Bitzek et al.
    2006), first with the chains held straight, then with everything free.  For soft harmonic
    disks this reaches the same kind of jammed state as a slow compression.
    ftol        stop when the largest force on any disk is below this (force units).
    max_steps   FIRE iterations per stage; not converging is an error, not a silent result.
    dt_max      largest FIRE step, as a fraction of the integrator's stability bound.
    """

    ftol: float = field(default=1e-3, metadata=fields.PACKING)
    max_steps: int = field(default=200_000, metadata=fields.PACKING)
    dt_max: float = field(default=0.5, metadata=fields.PACKING)

    def __post_init__(self):
        require(self.ftol > 0, "ftol", self.ftol, "must be > 0", "use e.g. 1e-3")
        require(self.max_steps > 0, "max_steps", self.max_steps, "must be > 0", "use e.g. 200000")
        require(0 < self.dt_max <= 1, "dt_max", self.dt_max, "must be in (0, 1]", "use 0.5")


@dataclass(frozen=True)
class Protocol:
    """How the strain is applied.

    kind       "steady": constant rate up to ``strain``.
               "cyclic": triangular strain wave 0 -> +amplitude -> -amplitude -> 0, ``cycles``
               times, at constant |rate| (Fig. 3b).
    rate       strain rate gamma-dot (1/time), > 0.  The paper uses 1e-3 ... 5e-2.
    strain     final strain of a steady run.
    amplitude  strain amplitude of a cyclic run.
    cycles     number of full cycles of a cyclic run.
    ramp       strain over which a steady run's rate rises linearly from 0 to ``rate`` (0, the
               default and the paper's reading: the boundary moves at ``rate * Ly`` from the
               first step).  A large box needs one: its sliding plane's images would hit the
               resting packing at ``rate * Ly`` (51 length units per time at N = 262144 and rate
               5e-2, where a contact stops a disk only within ~2 diameters: disks pass through
               each other).  The rate is then ``rate * t / t_r`` for ``t < t_r = 2 ramp /
               rate``, and the strain ``rate * t - ramp`` after it; samples stay at their
               nominal strains.
    """

    kind: str = "steady"
    rate: float = 0.05
    strain: float = 4.0
    amplitude: float = 1.0
    cycles: int = 3
    ramp: float = field(default=0.0, metadata=fields.ADDITIVE)  # added after results were stored

    def __post_init__(self):
        require(self.kind in ("steady", "cyclic"), "kind", self.kind, "unknown protocol",
                'use "steady" or "cyclic"')
        require(self.rate > 0, "rate", self.rate, "the strain rate must be positive",
                "give a rate between 1e-4 and 0.5 (shear direction is fixed: +x at the top)")
        require(self.rate <= 1.0, "rate", self.rate, "rates above 1 are outside the model's range",
                "use a rate <= 0.5 as in the tested range")
        require(self.strain > 0, "strain", self.strain, "must be > 0", "give the final strain, e.g. 4.0")
        require(self.amplitude > 0, "amplitude", self.amplitude, "must be > 0", "e.g. 1.0")
        require(self.cycles >= 1, "cycles", self.cycles, "must be >= 1", "e.g. 3")
        require(self.ramp >= 0, "ramp", self.ramp, "must be >= 0", "give the strain over which the rate rises, "
                "e.g. 0.05, or 0 for none")
        require(self.ramp == 0 or self.kind == "steady", "ramp", self.ramp, "a ramp applies to a steady run only",
                "remove ramp, or use kind = \"steady\"")
        require(self.ramp < self.strain or self.kind != "steady", "ramp", self.ramp,
                f"the run (strain {self.strain:g}) would end before the full rate is reached",
                f"use a ramp below the final strain, e.g. {self.strain / 20:g}")

    @property
    def strain_path(self):
        """Total accumulated |strain| of the run."""
        return self.strain if self.kind == "steady" else 4.0 * self.amplitude * self.cycles

    @property
    def ramp_time(self):
        """The ramp's duration t_r = 2 ramp / rate [time] (0: none)."""
        return 2.0 * self.ramp / self.rate

    def elapsed(self, strain_path):
        """rate x the time the run takes to reach ``strain_path`` (the strain path plus the
        ramp's lag): one step is ``rate * dt`` of it."""
        g = self.ramp
        if g == 0.0:
            return strain_path
        return strain_path + g if strain_path >= g else 2.0 * (strain_path * g) ** 0.5


@fields.extensible
@dataclass(frozen=True)
class Observables(Table):
    """Observables of a sheared packing, each off (omitted or ``= false``) or a sampling in
    strain units.  Chain observables are recorded only when the scene has chains.  Each
    observable declares its field here (``engine.observe``: its variables, units and measuring
    function in one declaration):"""

    declared_values: tuple = field(default=(), metadata=fields.DECLARED, repr=False)


def composition(scene):
    """Radii of all N particles: chain beads first, then the monomers (unshuffled).

    Beads of the small (large) radius count against the small (large) share, so that the
    overall composition -- and with it the box -- does not depend on the chain length."""
    n = scene.n_particles
    r_small, r_large = scene.radii
    ch = scene.chains
    nb = ch.count * ch.length if ch.active else 0
    n_mono = n - nb
    n_small = int(round(n * scene.small_fraction))
    if nb and math.isclose(ch.bead_radius, r_small):
        ns = n_small - nb
    elif nb and math.isclose(ch.bead_radius, r_large):
        ns = n_small
    else:
        ns = int(round(n_mono * scene.small_fraction))
    ns = min(max(ns, 0), n_mono)
    return np.concatenate([np.full(nb, ch.bead_radius), np.full(ns, r_small), np.full(n_mono - ns, r_large)])


#: the default leap-frog step (time units); see :class:`Numerics`
DEFAULT_DT = 0.005


def _round_down(x, digits=3):
    """``x`` > 0 rounded down to ``digits`` significant digits (a relative 1e-9 of slack, so
    that 0.6 x 1/60 gives 0.01 and not 0.00999)."""
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(x)))
    return math.floor(x * scale * (1.0 + 1e-9)) / scale


@dataclass(frozen=True)
class Numerics:
    """Integration settings.

    dt           leap-frog time step.  Default 0.005: below 0.9 of the stability bound for every
                 chain stiffness up to k_c = 100 (see ``engine.stability``); the accuracy-cost
                 study (studies/accuracy_cost.toml) measures what it costs and gains.
    dt_fraction  instead of ``dt``: the step as this fraction of the scene's own stability bound
                 (``engine.stability.dt_bound``), rounded down to three significant digits.  0
                 (default) means off: ``dt`` is used as given.  Resolved when the scene is built,
                 so the scene (and every task hash, result and cost) carries the plain ``dt`` it
                 runs at and no ``dt_fraction``: 0.6 gives 0.01 at k_c = 10, 0.00738 at k_c = 20
                 and 0.02 without a chain, the same distance from the stability limit in each.
                 Give ``dt`` or ``dt_fraction``, not both.
    dt_safety    a scene is refused when dt > dt_safety * stability bound.
    allow_unstable_dt  expert override of that refusal (blow-up detection still runs).
    skin         neighbour-list skin (length units).  1.0 was the fastest in LAMMPS on this
                 model; results do not depend on it beyond round-off.
    plane_rows   cell rows on each side of the sliding plane whose pairs form the separately,
                 often rebuilt part of the neighbour list (the plane slips at up to rate * Ly;
                 the bulk part is then rebuilt ~10x less often).  A speed knob: results do not
                 depend on it beyond round-off.  2 was fastest at N = 4096 and 65536.
    fast_deviation  when the bulk part of the list goes stale, the bulk particles that have moved
                 more than fast_deviation x skin away from their row's mean displacement join the
                 often-rebuilt part instead of the whole list being rebuilt (0 switches it off).
                 A chain drags its beads and their neighbours ahead of the flow: at N = 4096 this
                 cuts the full rebuilds of the Fig. 1 scenes at L = W / 2W from 249 / 410 to
                 ~30 / ~100 per 8000 steps.  A speed knob: results do not depend on it beyond
                 round-off.  0.25 leaves the bulk at least a quarter of the skin of slack.
    block_rows   cell rows per strip of the neighbour list's blocks, the units of work that
                 threads share (see "Blocks" in ``engine.partition``).  Fixed by the scene, not
                 the machine, so a run gives the same bits on any number of threads; it sets
                 the order of the force sums, so results depend on it at round-off only.  2
                 (the fewest that keep nearly every pair of the often-rebuilt part inside one
                 block) gives N = 4096 16 blocks and N = 65536 66, enough for ~8 / ~33 threads.
    z_contact    coordination used in the static stability bound (contacts per disk).
    max_overlap  blow-up when an overlap exceeds this fraction of the pair's contact distance
                 r_i + r_j (1 = coincident centres; 1.0 switches the alarm off).  At
                 phi = 1.1624 the relaxed packing's largest overlap is ~0.3 of it and shear
                 takes it to ~0.5 (more in the start-up shock of large boxes, where the images
                 hit the resting packing at rate * Ly); 0.9 is a disk through another.
    max_speed    blow-up when any speed exceeds this multiple of max(rate * Ly, 1).
    max_start_stop  a run that starts at its full rate (no ``protocol.ramp``) is refused when a
                 contact would need more than this many small-disk radii to stop a disk hit by
                 the sliding plane's images, (rate * Ly) / sqrt(2 k_g / m): such a start drives
                 disks through each other and stops on the overlap alarm within a few steps.  2
                 from a scan (2026-12-18, docs/notes.md): N = 1024 ran at 2.0 and blew up at 2.4
                 on every dt from 0.001 to 0.004, N = 262144 at rate 5e-2 (2.1) blew up, N = 65536
                 (1.0) runs.
    """

    dt: float = DEFAULT_DT
    dt_fraction: float = field(default=0.0, metadata=fields.ADDITIVE)
    dt_safety: float = 0.9
    allow_unstable_dt: bool = False
    skin: float = field(default=1.0, metadata=fields.PACKING)
    plane_rows: int = field(default=2, metadata=fields.PACKING)
    fast_deviation: float = 0.25
    block_rows: int = field(default=2, metadata=fields.PACKING)
    z_contact: int = field(default=6, metadata=fields.PACKING)
    max_overlap: float = 0.9
    max_speed: float = 20.0
    max_start_stop: float = field(default=2.0, metadata=fields.ADDITIVE)

    def __post_init__(self):
        require(self.dt > 0, "dt", self.dt, "must be > 0", "use the default 0.005")
        require(0 <= self.dt_fraction <= 1, "dt_fraction", self.dt_fraction,
                "must be in [0, 1] (a fraction of the stability bound; 0 switches it off)",
                "use e.g. 0.6, or give numerics.dt instead")
        require(self.dt_fraction == 0 or self.dt == DEFAULT_DT, "dt_fraction", self.dt_fraction,
                f"sets the time step itself, but numerics.dt = {self.dt} is given too",
                "give numerics.dt or numerics.dt_fraction, not both")
        require(self.dt_fraction <= self.dt_safety or self.allow_unstable_dt, "dt_fraction", self.dt_fraction,
                f"above numerics.dt_safety = {self.dt_safety}, the largest stable fraction of the bound",
                f"use dt_fraction <= {self.dt_safety} (0.6 is what the paper's studies use)")
        require(0 < self.dt_safety <= 1, "dt_safety", self.dt_safety, "must be in (0, 1]", "use 0.9")
        require(self.skin > 0, "skin", self.skin, "must be > 0", "use 1.0")
        require(self.plane_rows >= 1, "plane_rows", self.plane_rows, "must be >= 1", "use 2")
        require(0 <= self.fast_deviation < 0.5, "fast_deviation", self.fast_deviation,
                "must be in [0, 0.5) (a fraction of the skin; 0 switches it off)", "use 0.25")
        require(self.block_rows >= 1, "block_rows", self.block_rows, "must be >= 1", "use 2")
        require(self.z_contact >= 1, "z_contact", self.z_contact, "must be >= 1", "use 6")
        require(0 < self.max_overlap <= 1, "max_overlap", self.max_overlap, "must be in (0, 1]", "use 0.9")
        require(self.max_speed > 0, "max_speed", self.max_speed, "must be > 0", "use 20")


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene(fields.SceneDict):
    """One sheared disk-chain packing run.

    n_particles        N, all disks including chain beads (the paper: N = 1024, 4096).
    phi                packing fraction (sum of disk areas / box area), 1.1624 in the paper.
    radii              the two disk radii, (1.0, 1.4).
    small_fraction     fraction of all disks with the small radius, 0.5.
    contact_stiffness  k_g of the harmonic contact F = k_g (r_i + r_j - R_ij), 300.
    damping            eta of the drag -eta v, 10.
    mass               disk mass m, 1.
    drive              "boundary" (default): Lees-Edwards images slide at rate * Ly, damping acts
                       against the lab frame, so shear enters at the sliding plane and decays
                       into the bulk -- the paper's shear band and exponential profile.
                       "affine": the damping acts relative to the streaming profile
                       rate * (y - Ly/2), shearing the bulk homogeneously (an alternative).
    """

    n_particles: int = field(default=1024, metadata=fields.PACKING)
    phi: float = field(default=1.1624, metadata=fields.PACKING)
    radii: tuple[float, float] = field(default=(1.0, 1.4), metadata=fields.PACKING)
    small_fraction: float = field(default=0.5, metadata=fields.PACKING)
    chains: Chains = field(default_factory=Chains, metadata=fields.PACKING)
    contact_stiffness: float = field(default=300.0, metadata=fields.PACKING)
    damping: float = 10.0
    mass: float = field(default=1.0, metadata=fields.PACKING)
    drive: str = "boundary"
    protocol: Protocol = field(default_factory=Protocol)
    observables: Observables = field(default_factory=Observables)
    numerics: Numerics = field(default_factory=Numerics, metadata=fields.PACKING)
    relax: Relax = field(default_factory=Relax, metadata=fields.PACKING)
    seed: int = field(default=0, metadata=fields.PACKING)

    kind = "sheared_packing"

    def __post_init__(self):
        fields.coerce_tables(self)
        require(self.n_particles >= 16, "n_particles", self.n_particles, "too few disks",
                "use at least 16 (the paper uses 1024 and 4096)")
        require(self.n_particles <= MAX_PARTICLES, "n_particles", self.n_particles,
                f"beyond this engine's range (at most {MAX_PARTICLES:.0e}: the arrays of one run would need "
                f"~{self.n_particles * 400 / 1e9:.3g} GB)", "use at most 4 million disks (the paper uses 1024 and 4096)")
        require(0.1 <= self.phi <= 2.0, "phi", self.phi, "outside the range this packing can reach",
                "use 0.85 ... 1.2 (the paper: 1.1624; jamming is at 0.844)")
        require(len(self.radii) == 2 and min(self.radii) > 0, "radii", self.radii,
                "need two positive radii", "use [1.0, 1.4]")
        require(0 <= self.small_fraction <= 1, "small_fraction", self.small_fraction, "must be in [0, 1]", "use 0.5")
        require(self.contact_stiffness > 0, "contact_stiffness", self.contact_stiffness, "must be > 0", "use 300")
        require(self.damping >= 0, "damping", self.damping, "must be >= 0", "use 10 (0 gives NVE)")
        require(self.mass > 0, "mass", self.mass, "must be > 0", "use 1")
        require(self.drive in ("boundary", "affine"), "drive", self.drive, "unknown drive",
                'use "boundary" or "affine"')
        require(self.seed >= 0, "seed", self.seed, "must be >= 0", "use a non-negative integer")
        if self.chains.active:
            require(self.chains.count * self.chains.length <= self.n_particles // 2, "chains.length",
                    self.chains.length, "chains would take more than half of the disks",
                    "use fewer or shorter chains, or more n_particles")
        # the checks that need the algorithms (stability bound, force terms, placement) are the
        # kind's: this module describes a run and imports none of them
        kinds.get(self.kind).check(self)

    def check_steps(self):
        """Refuse a run of more than MAX_STEPS steps (after the time step is resolved)."""
        steps = self.protocol.elapsed(self.protocol.strain_path) / (self.protocol.rate * self.numerics.dt)
        field_ = "protocol.strain" if self.protocol.kind == "steady" else "protocol.cycles"
        require(steps <= MAX_STEPS, field_, getattr(self.protocol, field_.split(".")[1]),
                f"the run would take {steps:.3g} time steps (at most {MAX_STEPS:.0e})",
                "shear to a smaller strain, at a higher rate, or with fewer cycles")

    def resolve_dt(self, bound):
        """Set dt from ``numerics.dt_fraction`` of the stability ``bound`` (rounded down to three
        significant digits), if a fraction is given."""
        if self.numerics.dt_fraction:
            dt = _round_down(self.numerics.dt_fraction * bound)
            object.__setattr__(self, "numerics", dataclasses.replace(self.numerics, dt=dt, dt_fraction=0.0))

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    def omega_max(self):
        """Upper bound of the highest vibration frequency (1/time); see ``engine.stability``."""
        return kinds.get(self.kind).omega_max(self)

    def features(self):
        """Names of the force terms this scene declares (what observables may need)."""
        return kinds.get(self.kind).features(self)

    # -- what determines the prepared sample ----------------------------------------------------
    def packing_dict(self):
        """Everything that determines the prepared packing, bit for bit: the fields the
        preparation reads, as their declarations say (metadata :data:`engine.fields.PACKING`:
        the composition and seed, the FIRE settings, what sets FIRE's step, the neighbour list's
        layout), and the preparation algorithm's version (:data:`engine.packing.PREPARATION`).
        Runs that differ only in anything else (rate, protocol, drive, damping, observables, dt,
        the blow-up alarms, rules applied only while shearing) start from the same sample."""
        return {"kind": "packing", "preparation": kinds.get(self.kind).preparation, **fields.packing_fields(self)}

    # -- derived quantities ---------------------------------------------------------------------
    @property
    def box_length(self):
        radii = composition(self)
        area = float(sum(math.pi * r * r for r in radii))
        return math.sqrt(area / self.phi)
