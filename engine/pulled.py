"""The pulled-chain model (paper, last results paragraph; Figs. 3d, 4c, 4d).

L point particles of mass m joined in sequence by springs of constant k_c and rest length r_0.
Particle 0 is the driven bead: held at height y = W and moved at constant velocity v_x along
x (it stands for the chain end caught in the shear band).  Every other particle i feels

    f_drag,i = -c |y_i - y_{i+1}| v_x,i e_x - c |x_i - x_{i+1}| v_y,i e_y     (drag of the medium)
    f_damp,i = -eta v_i                                                       (uniform damping)

plus its spring forces, where i+1 is its lower neighbour.  There is no contact search and no
Lees-Edwards box in this scene.

The drag law.  The paper writes f_drag ∝ δy v_x: the medium resists a segment's horizontal motion
in proportion to the segment's vertical extent (its cross-section to the flow).  Read literally
(``drag_law = "horizontal"``) nothing resists the chain's vertical motion but eta.  The default,
``"projected"``, completes the same idea for the other axis (resistive-force theory of a slender
segment): vertical motion is resisted by the horizontal extent, c |δx| v_y.  The x part, the only
one the paper's horizontal drive needs to state, is the paper's formula unchanged.  Only the
projected law reproduces the paper's Fig. 4c (higher peaks for softer chains): a stretched soft
chain cannot swing up behind the bead quickly, because its stretched horizontal part resists the
rise, so its vertical part keeps ploughing through the medium longer.  Measured over c in
[0.5, 4], eta in [0.01, 0.1], v_x in [0.1, 1]: the projected law gives peaks higher and later for
k_c = 0.3 -> 0.2 -> 0.1 and for L = 10 -> 20 -> 30 almost everywhere; the literal law gives softer
chains later but never higher peaks (softer 2-6% lower), in a scan of c in [0.01, 10], eta in
[0.001, 0.3], v_x in [0.01, 1] with either bottom-bead rule.  ``"isotropic"`` (c |δy| on both
axes) is offered too and behaves like the literal law.

Other model choices the paper leaves open, with their defaults:
  * the bottom particle has no lower neighbour: by default it takes the extents of the segment
    above it (``bottom_drag = "upper"``).  ``"none"`` gives it no drag term but eta; with the
    projected law its free end then keeps fluttering behind the chain and F_tot never settles.
  * initial shape: straight at rest length, hanging from the driven bead at ``orientation``
    degrees from the x axis, the main engine's convention: 90 (default) hangs straight down (the
    natural reading of "the top is pulled", and the paper's perpendicular chain); below 90 the
    bottom starts behind the driven bead (-x; tilted with the shear), above 90 ahead of it.
    Measured (projected law, L = 30): the softer-higher-later ordering holds at every start
    from 30 to 150 degrees, but the peak height depends steeply on the tilt near 90 (k_c = 0.3:
    2.17 at 90, 2.74 at 89, 4.0 at 80): a hanging chain has no horizontal extent, so nothing
    resists its first rise; tilted, it is held down from the start.
  * W defaults to (L-1) r_0 sin(orientation) so the bottom bead starts at y = 0; W only shifts
    coordinates.
  * F_tot is the force the driven bead exerts on the chain, i.e. the force of the first
    spring on particle 1 (its magnitude and x component are recorded).
  * integration: leap-frog with the damping and drag taken at mid-step (implicitly), as in
    the main engine; stable for dt < 2 / sqrt(4 k_c / m) whatever the drag.
  * c = 1, eta = 0.02, v_x = 0.3: where the projected law's k_c ordering is clear (peaks 2.18,
    2.25, 2.39 at t = 690, 1010, 2045 for k_c = 0.3, 0.2, 0.1, L = 30) while the chain still
    settles within the run lengths of a test (to 1% of eta v_x (L-1) by t ~ 32000 at k_c = 0.3).
    Smaller eta makes the ordering stronger and the settling slower; at eta = 0.01 the ordering
    stops being monotonic above k_c ~ 1 (k_c = 3 peaks above k_c = 0.3).
  * duration 12000: the rise, the peak and most of the drop at every k_c of Fig. 4c.
Units: the model's own (r_0 = 1, m = 1); time in those units.
"""

import dataclasses
import math
from collections import namedtuple
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from numba import njit

from . import fields
from . import kinds
from .catalogue import Catalogue, Observable, Variable
from .errors import InstabilityError, SceneError
from .fields import require
from .sampling import Sampling
from .status import NONFINITE, OK


#: drag laws of the pulled-chain model -> the kernel's integer code
DRAG_LAWS = {"horizontal": 0, "isotropic": 1, "projected": 2}


PULLED = Catalogue("pulled_chain", unit="time")


def _force(m, spec, shared):
    d = m.pos[1] - m.pos[0]
    r = float(np.hypot(*d))
    g = m.scene.stiffness * (r - m.scene.rest_length) / r
    fx, fy = -g * d  # force of the first spring on particle 1
    return {"F_tot": np.array(math.hypot(fx, fy)), "F_x": np.array(fx)}


def _f_perp(m, spec, shared):
    d = np.diff(m.pos, axis=0)
    return {"f_perp": np.array(np.abs(d[:, 1]).sum() / np.hypot(d[:, 0], d[:, 1]).sum())}


def _configuration(m, spec, shared):
    return {"bead_x": m.pos[:, 0].copy(), "bead_y": m.pos[:, 1].copy()}


PULLED.declare(Observable(
    "force", "the force the driven bead exerts on the chain",
    (Variable("F_tot", "force", "magnitude of the force the driven bead exerts on the chain", symbol=r"$F_{tot}$"),
     Variable("F_x", "force", "x component of the force the driven bead exerts on the chain")),
    _force, default=Sampling(every=2.0), warm_up=Sampling(every=0.5)))
PULLED.declare(Observable(
    "f_perp", "fraction of the chain's length perpendicular to the pulling",
    (Variable("f_perp", "1", "fraction of chain length perpendicular to the pulling, sum|dy| / sum|dr|",
              symbol=r"$f_\perp$"),),
    _f_perp, default=Sampling(every=2.0), warm_up=Sampling(every=0.5)))
PULLED.declare(Observable(
    "configuration", "every bead's position",
    (Variable("bead_x", "length", "bead position x", ("bead",)),
     Variable("bead_y", "length", "bead position y", ("bead",))),
    _configuration, warm_up=Sampling(every=0.5)))

#: which observables a pulled-chain scene records (cadences in time units)
PulledObservables = PULLED.table_class(
    "PulledObservables", __name__, """Observables of the pulled-chain model; cadences in time units.""")


@dataclass(frozen=True)
class PulledChainScene(fields.SceneDict):
    """A single chain dragged by one end through a viscous medium.

    length       number of particles L (the paper: 10, 20, 30).
    stiffness    spring constant k_c (the paper: 0.1 ... 0.3).
    rest_length  r_0 = 1.
    drag         prefactor c of the drag (see drag_law).
    damping      uniform damping eta.
    velocity     v_x of the driven bead.
    height       W, the driven bead's height (None: (L-1) r_0 sin(orientation)).
    orientation  initial angle of the straight chain from x, degrees; 90 hangs straight down.
    bottom_drag  "none" or "upper" (see module docs).
    drag_law     "projected" (c|dy| v_x along x, c|dx| v_y along y), "horizontal" (the x part
                 only, the paper's formula read literally) or "isotropic" (c|dy| on both).
    mass         particle mass, 1.
    duration     simulated time.
    dt           time step; refused above dt_safety x 2 / sqrt(4 k_c / m).
    """

    length: int = 30
    stiffness: float = 0.3
    rest_length: float = 1.0
    drag: float = 1.0
    damping: float = 0.02
    velocity: float = 0.3
    height: Optional[float] = None
    orientation: float = 90.0
    bottom_drag: str = "upper"
    drag_law: str = "projected"
    mass: float = 1.0
    duration: float = 12000.0
    dt: float = 0.05
    dt_safety: float = 0.9
    allow_unstable_dt: bool = False
    observables: PulledObservables = field(default_factory=PulledObservables)
    seed: int = 0

    kind = "pulled_chain"

    def __post_init__(self):
        fields.coerce_tables(self)
        require(self.length >= 2, "length", self.length, "a chain needs at least 2 particles", "use e.g. 30")
        require(self.stiffness > 0, "stiffness", self.stiffness, "must be > 0", "the paper uses 0.1 ... 0.3")
        require(self.rest_length > 0, "rest_length", self.rest_length, "must be > 0", "use 1.0")
        require(self.drag >= 0, "drag", self.drag, "must be >= 0", "use 1.0")
        require(self.damping >= 0, "damping", self.damping, "must be >= 0", "use 0.02")
        require(self.velocity > 0, "velocity", self.velocity, "must be > 0", "use e.g. 0.3")
        require(0.0 <= self.orientation <= 180.0, "orientation", self.orientation, "outside 0 ... 180 degrees",
                "use 90 (hanging straight down), less to start tilted behind the driven bead")
        require(self.bottom_drag in ("none", "upper"), "bottom_drag", self.bottom_drag, "unknown choice",
                'use "none" or "upper"')
        require(self.drag_law in DRAG_LAWS, "drag_law", self.drag_law, "unknown drag law",
                'use "projected" (default), "horizontal" or "isotropic"')
        require(self.mass > 0, "mass", self.mass, "must be > 0", "use 1")
        require(self.duration > 0, "duration", self.duration, "must be > 0", "e.g. 12000")
        require(self.dt > 0, "dt", self.dt, "must be > 0", "use 0.05")
        require(self.length <= 100_000, "length", self.length, "beyond this model's range (at most 1e5 particles)",
                "use e.g. 30 (the paper: 10, 20, 30)")
        require(self.duration / self.dt <= 1e11, "duration", self.duration,
                f"the run would take {self.duration / self.dt:.3g} time steps (at most 1e11)", "use e.g. 12000")
        self.observables.check(self.duration, self.features(), SceneError)
        bound = 2.0 / self.omega_max()
        if self.dt > self.dt_safety * bound and not self.allow_unstable_dt:
            raise SceneError("dt", self.dt,
                             f"above the stability limit {self.dt_safety * bound:.4g} (= {self.dt_safety} x "
                             f"bound {bound:.4g} from k_c = {self.stiffness})",
                             f"use dt <= {self.dt_safety * bound:.4g}, or allow_unstable_dt = true")

    def omega_max(self):
        return math.sqrt(4.0 * self.stiffness / self.mass)

    def features(self):
        """The pulled chain has no registered force terms; its observables need none."""
        return set()

    @property
    def W(self):
        if self.height is not None:
            return self.height
        return (self.length - 1) * self.rest_length * math.sin(math.radians(self.orientation))

    def initial_positions(self):
        """(L, 2) bead positions at t = 0: straight at rest length from the driven bead at (0, W)."""
        th = math.radians(self.orientation)
        cos = 0.0 if self.orientation == 90.0 else math.cos(th)  # exactly vertical when hanging
        s = np.arange(self.length) * self.rest_length
        return np.stack([-s * cos, self.W - s * math.sin(th)], axis=1)

    def packing_dict(self):
        return None


#: the pulled chain's constants: dt [time], mass, k [force / length] spring constant, r0 [length]
#: rest length, c drag prefactor, eta [mass / time] damping, v_drive [length / time], W [length]
#: the driven bead's height, bottom_upper (bool), law (the drag law's code, DRAG_LAWS)
PulledParams = namedtuple("PulledParams", ["dt", "mass", "k", "r0", "c", "eta", "v_drive", "W", "bottom_upper", "law"])


def pulled_params(scene):
    return PulledParams(float(scene.dt), float(scene.mass), float(scene.stiffness), float(scene.rest_length),
                        float(scene.drag), float(scene.damping), float(scene.velocity), float(scene.W),
                        scene.bottom_drag == "upper", DRAG_LAWS[scene.drag_law])


@njit(cache=True, nogil=True)
def pulled_time_loop(pos, vel, step0, nsteps, params):
    """Advance the pulled chain by ``nsteps`` steps of ``params.dt`` (in place).

    ``law``: 0 horizontal (x drag c|dy|), 1 isotropic (c|dy| on x and y), 2 projected (c|dy| on x,
    c|dx| on y); dy, dx are the extents of the segment to the lower neighbour (the upper one for the
    bottom bead when ``bottom_upper``).  Returns OK, or NONFINITE when a value became non-finite."""
    dt, mass, k, r0, c, eta, v_drive, W, bottom_upper, law = params
    n = pos.shape[0]
    f = np.zeros((n, 2))
    for s in range(nsteps):
        t = (step0 + s) * dt
        pos[0, 0] = v_drive * t
        pos[0, 1] = W
        f[:, :] = 0.0
        for b in range(n - 1):
            dx = pos[b + 1, 0] - pos[b, 0]
            dy = pos[b + 1, 1] - pos[b, 1]
            r = math.sqrt(dx * dx + dy * dy)
            g = k * (r - r0) / r
            f[b, 0] += g * dx
            f[b, 1] += g * dy
            f[b + 1, 0] -= g * dx
            f[b + 1, 1] -= g * dy
        bad = False
        # the bottom bead's extents, taken before bead n-2 moves in the loop below
        bot_y = abs(pos[n - 2, 1] - pos[n - 1, 1]) if bottom_upper else 0.0
        bot_x = abs(pos[n - 2, 0] - pos[n - 1, 0]) if bottom_upper else 0.0
        for i in range(1, n):
            if i < n - 1:
                ext_y = abs(pos[i, 1] - pos[i + 1, 1])
                ext_x = abs(pos[i, 0] - pos[i + 1, 0])
            else:
                ext_y = bot_y
                ext_x = bot_x
            if law == 0:
                cy = 0.0
            elif law == 1:
                cy = c * ext_y
            else:
                cy = c * ext_x
            gx = (eta + c * ext_y) * dt / (2.0 * mass)
            gy = (eta + cy) * dt / (2.0 * mass)
            vel[i, 0] = (vel[i, 0] * (1.0 - gx) + dt * f[i, 0] / mass) / (1.0 + gx)
            vel[i, 1] = (vel[i, 1] * (1.0 - gy) + dt * f[i, 1] / mass) / (1.0 + gy)
            pos[i, 0] += dt * vel[i, 0]
            pos[i, 1] += dt * vel[i, 1]
            if not (math.isfinite(pos[i, 0]) and math.isfinite(pos[i, 1])):
                bad = True
        if bad:
            return NONFINITE
    t = (step0 + nsteps) * dt
    pos[0, 0] = v_drive * t
    pos[0, 1] = W
    vel[0, 0] = v_drive
    vel[0, 1] = 0.0
    return OK


class PulledChain:
    """The state of one pulled-chain run (the model the driver steps).  Sample grids are in time;
    their ``strain`` and ``strain_path`` hold the driven bead's displacement."""

    def __init__(self, scene, packing=None, threads=1):
        self.scene = scene
        n = scene.length
        self.pos = scene.initial_positions()
        self.vel = np.zeros((n, 2))
        self.vel[0, 0] = scene.velocity
        self.step = 0
        self.extent = scene.duration
        self.per_step = scene.dt
        self.params = pulled_params(scene)

    @property
    def threads(self):
        """One, whatever is asked: a chain of tens of beads is too little to share."""
        return 1

    @threads.setter
    def threads(self, k):
        pass

    def features(self):
        return set()

    def advance(self, nsteps):
        s = self.scene
        if nsteps <= 0:
            return
        e = self.step + nsteps
        st = pulled_time_loop(self.pos, self.vel, self.step, nsteps, self.params)
        if st != OK:
            raise InstabilityError("non-finite positions", e, e * s.dt * s.velocity, s.dt, s.dt / 2)
        self.step = e

    def ready(self):
        pass

    def state(self):
        return {"pos": self.pos.copy(), "vel": self.vel.copy(), "step": np.array(self.step)}

    def restore(self, st):
        self.pos[:] = st["pos"]
        self.vel[:] = st["vel"]
        self.step = int(st["step"])

    def grid(self, steps, marks):
        return {"step": steps, "time": marks, "strain": marks * self.scene.velocity,
                "strain_path": marks * self.scene.velocity}

    def summary(self):
        return {"n_builds": 0, "box": (np.nan, np.nan)}


def _warm_up(scene):
    """A 4-bead chain with the scene's observables (the kernel has one specialisation)."""
    obs = scene.observables.warm_up()
    return dataclasses.replace(scene, length=4, duration=1.0, observables=obs, height=None)


#: measured on one core of the development machine: bead-steps per second (for estimates only)
SPEED = 40e6


def _cost(scene):
    steps = int(round(scene.duration / scene.dt))
    return steps * scene.length, steps * scene.length / SPEED, 0.0


kinds.register(kinds.SceneKind(
    name=PulledChainScene.kind, scene_class=PulledChainScene, model=PulledChain, catalogue=PULLED,
    sample_dim=lambda scene: "pull_time",
    axes={
        "chain_length": ("length", "1", "beads per chain L"),
        "chain_stiffness": ("stiffness", "force/length", "spring constant k_c"),
        "orientation": ("orientation", "degree", "initial chain angle from the flow"),
        "velocity": ("velocity", "length/time", "velocity of the driven bead"),
        "drag": ("drag", "1", "drag prefactor c"),
        "damping": ("damping", "mass/time", "damping eta"),
        "seed": ("seed", "1", "sample seed"),
        "dt": ("dt", "time", "time step"),
    },
    warm_up=_warm_up, checkpoint_every=500.0, cost=_cost,
    extent=lambda scene: scene.duration,
    deterministic=True))  # the chain starts straight and nothing is random: the seed is unused
