"""The time-step stability bound, and the refusal of scenes that exceed it.

Leap-frog (with the damping taken at mid-step) is stable for dt < 2 / omega_max, where
omega_max^2 is the largest eigenvalue of the stiffness matrix divided by the mass.  By
Gershgorin's theorem that eigenvalue is at most the largest row sum, 2 * sum_s k_s over the
springs s touching one particle.  So

    contacts only:   omega_max^2 <= 2 * z * k_g / m
    chain bead:      omega_max^2 <= 2 * (2 * k_c * k_g + z_b * k_g) / m

Each force term states its share of that sum per particle class (monomer, chain bead), and the
bound is the largest class sum; with
z the contact number (``numerics.z_contact``, default 6, a dense 2D packing's typical
maximum) and z_b = z - 2 contacts besides its two bonds (with bonded contacts on, each bond
adds k_g in compression).  For an infinite chain the bond term is exact (its highest mode has
omega^2 = 4 k / m).  Measured in LAMMPS on this model (field notes): no chain stable to
dt ~ 0.045 (our bound 0.033); k_c = 10 to ~0.0175 (bound 0.0167); k_c = 20 to ~0.0125 (bound
0.0123).  The bound is therefore a safe, slightly conservative limit.
"""

import math

from .errors import SceneError
from .terms import declared


def omega_max(scene, classes=None, relax=False):
    """Upper bound of the highest vibration frequency (1/time) of a sheared packing scene: the
    Gershgorin bound over the particle classes, summing each declared force term's
    :meth:`~engine.terms.base.Term.stiffness`.  ``classes`` (default: all) limits it to those
    particle classes (FIRE steps at the monomers' bound and slows the beads by their inertia);
    ``relax``: only the terms FIRE uses (a rule applied while shearing adds no stiffness anyway)."""
    rows = {}
    for term in declared(scene, relax):
        for cls, k in term.stiffness(scene).items():
            if classes is None or cls in classes:
                rows[cls] = rows[cls] + k if cls in rows else k
    w2 = max(2.0 * k / scene.mass for k in rows.values())
    return math.sqrt(w2)


def dt_bound(scene):
    """Largest stable leap-frog step (time units) for a scene of any kind: 2 / omega_max.
    Every scene kind states its own ``omega_max()`` (the pulled chain: 2 sqrt(k_c / m))."""
    return 2.0 / scene.omega_max()


def start_stop(scene):
    """How far a contact needs to stop a disk hit by the sliding plane's images at the start of
    a run at full rate: (rate * Ly) / omega with omega = sqrt(2 k_g / m), in small-disk radii."""
    p = scene.protocol
    omega = math.sqrt(2.0 * scene.contact_stiffness / scene.mass)
    return p.rate * scene.box_length / omega / min(scene.radii)


def check_start(scene):
    """Refuse a run that starts at full rate so fast that disks would pass through each other
    (:func:`start_stop` above ``numerics.max_start_stop``), naming the fix: a ramp for a steady
    run, a lower rate or a smaller box for a cyclic one."""
    p, limit = scene.protocol, scene.numerics.max_start_stop
    stop = start_stop(scene)
    if p.ramp > 0 or stop <= limit:
        return stop
    problem = (f"the sliding plane's images would hit the resting packing at rate x Ly = "
               f"{p.rate * scene.box_length:.3g} length units per time, and a contact needs {stop:.2g} "
               f"small-disk radii to stop a disk (at most numerics.max_start_stop = {limit:g}): disks would "
               f"pass through each other at start-up")
    if p.kind == "steady":
        raise SceneError("protocol.ramp", p.ramp, problem,
                         "ramp the rate up from rest, e.g. protocol.ramp = 0.05 (the strain over which it rises)")
    raise SceneError("protocol.rate", p.rate, problem,
                     f"use a rate below {p.rate * limit / stop:.3g} or a smaller box (a cyclic run has no ramp)")


def check_scene(scene):
    """Refuse a scene whose dt exceeds ``dt_safety`` times the bound (unless overridden)."""
    num = scene.numerics
    bound = dt_bound(scene)
    limit = num.dt_safety * bound
    if num.dt > limit and not num.allow_unstable_dt:
        raise SceneError(
            "numerics.dt",
            num.dt,
            f"above the stability limit {limit:.4g} (= {num.dt_safety} x bound {bound:.4g} from the "
            f"stiffest spring)",
            f"use numerics.dt <= {limit:.4g}, or set numerics.allow_unstable_dt = true if you know why",
        )
    return bound
