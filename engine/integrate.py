"""Integration: the leap-frog time loop, one jitted kernel for many steps.

Equation of motion (paper): m dv/dt = F - eta (v - u(y)), with u = 0 for the boundary drive
(damping against the lab frame) and u = rate (y - Ly/2) for the affine drive.  Leap-frog with
the damping at mid-step,
    v(n+1/2) (1 + c) = v(n-1/2) (1 - c) + dt F(x_n) / m + 2 c u,   c = eta dt / (2 m)
    x(n+1) = x(n) + dt v(n+1/2),
which is second order, exact for a free damped particle's steady drift and stable for
dt < 2 / omega_max whatever eta.  Velocities are the half-step ones.

The kernel runs ``nsteps`` steps without returning to Python.  Forces come from the tuple of
the scene's force terms (:mod:`engine.terms`), so numba compiles one version per set of
declared terms, with no code of the absent ones.  Each step first lets terms that change the
bonded structure do so (a bond breaking), then keeps the neighbour list valid (see
:func:`engine.partition.refresh`), so that on return it is valid for the current positions.  It
returns a status code of :mod:`engine.status`: OK, NONFINITE, OVERLAP, SPEED, or LIST_FULL
(grow the list, redo the returned rebuild mode, call again).
"""

import math
from collections import namedtuple

from numba import njit

from .partition import CHECK, FULL, refresh
from .space import strain_and_rate, wrap_particles, wrapped_offset
from .status import LIST_FULL, NONFINITE, OK, OVERLAP, SPEED
from .terms import Frame, compute_forces, update_topology

#: pos, vel, force (N, 2) [length, length / time, force]; rad (N,) [length]
Particles = namedtuple("Particles", ["pos", "vel", "force", "rad"])
#: dt [time], mass [mass], eta [mass / time]; box Lx, Ly [length]; protocol (0 steady, 1 cyclic),
#: rate [1 / time], amplitude [1]; affine (bool: damping against the streaming profile);
#: vmax [length / time]: the speed alarm
Drive = namedtuple("Drive", ["dt", "mass", "eta", "Lx", "Ly", "protocol", "rate", "amplitude", "affine", "vmax"])


@njit(cache=True, nogil=True)
def _any_nonfinite(vel):
    for i in range(vel.shape[0]):
        if not (math.isfinite(vel[i, 0]) and math.isfinite(vel[i, 1])):
            return True
    return False


@njit(cache=True, nogil=True)
def advance(particles, drive, nl, params, step0, nsteps):
    """Advance from step ``step0`` by ``nsteps``.  Returns (status, steps done, pairs needed,
    full rebuilds, cross rebuilds, rebuild mode to retry after growing the list)."""
    pos, vel, force, rad = particles
    dt, mass, eta, Lx, Ly = drive.dt, drive.mass, drive.eta, drive.Lx, drive.Ly
    counts = nl.counts
    margin = nl.margin
    zone = nl.zone
    n = pos.shape[0]
    c = eta * dt / (2.0 * mass)
    a = 1.0 - c
    inv = 1.0 / (1.0 + c)
    dtm = dt / mass
    vmax2 = drive.vmax * drive.vmax
    full = 0
    cross = 0
    for k in range(nsteps):
        t = (step0 + k) * dt
        strain, rnow = strain_and_rate(t, drive.protocol, drive.rate, drive.amplitude)
        offset = wrapped_offset(strain, Lx, Ly)
        if update_topology(params, Frame(pos, rad, Lx, Ly, offset, nl.pi, nl.pj, nl.pc, 0)) > 0:
            counts[0] = -1  # the bonded structure changed: rebuild the list with the new exclusions
        if counts[0] < 0:
            what, need = refresh(nl, pos, rad, Lx, Ly, offset, strain, FULL)
            if need > nl.pi.shape[0]:
                return LIST_FULL, k, need, full, cross, FULL
            full += 1
        npairs = counts[0] + counts[1]
        worst = compute_forces(params, Frame(pos, rad, Lx, Ly, offset, nl.pi, nl.pj, nl.pc, npairs), force)
        if worst > 0:
            return OVERLAP, k, npairs, full, cross, CHECK
        vz2 = 0.0  # largest squared speed of sliding-plane (zone) particles, and of the others
        vb2 = 0.0
        tot = 0.0  # sum of the squared speeds: not finite if any is not
        c2 = 2.0 * c
        affine = drive.affine
        for i in range(n):
            ux = 0.0
            if affine:
                ux = rnow * (pos[i, 1] - 0.5 * Ly)
            vx = (vel[i, 0] * a + dtm * force[i, 0] + c2 * ux) * inv
            vy = (vel[i, 1] * a + dtm * force[i, 1]) * inv
            vel[i, 0] = vx
            vel[i, 1] = vy
            pos[i, 0] += dt * vx
            pos[i, 1] += dt * vy
            v2 = vx * vx + vy * vy
            tot += v2
            # selects, not branches: the maxima are exact whatever the order
            z = zone[i]
            vz2 = max(vz2, v2 if z else 0.0)
            vb2 = max(vb2, 0.0 if z else v2)
        if not math.isfinite(tot):  # a non-finite speed, or finite ones whose sum overflows
            return (NONFINITE if _any_nonfinite(vel) else SPEED), k, npairs, full, cross, CHECK
        if max(vz2, vb2) > vmax2:
            return SPEED, k, npairs, full, cross, CHECK
        t2 = (step0 + k + 1) * dt
        strain2, rate2 = strain_and_rate(t2, drive.protocol, drive.rate, drive.amplitude)
        offset2 = wrapped_offset(strain2, Lx, Ly)
        wrap_particles(pos, vel, Lx, Ly, offset2, rate2 * Ly)
        # the most a bulk pair / a pair with a plane particle can have changed in this step
        vz = math.sqrt(vz2) * dt
        vb = math.sqrt(vb2) * dt
        margin[0] -= 2.0 * vb
        margin[1] -= vz + max(vz, vb) + abs(rate2) * Ly * dt
        what, need = refresh(nl, pos, rad, Lx, Ly, offset2, strain2, CHECK)
        if need > nl.pi.shape[0]:
            return LIST_FULL, k + 1, need, full, cross, what
        if what == FULL:
            full += 1
        elif what != CHECK:
            cross += 1
    return OK, nsteps, counts[0] + counts[1], full, cross, CHECK
