"""Integration: the leap-frog time loop, one jitted kernel for many steps.

Equation of motion (paper): m dv/dt = F - eta (v - u(y)), with u = 0 for the boundary drive
(damping against the lab frame) and u = rate (y - Ly/2) for the affine drive.  Leap-frog with
the damping at mid-step,
    v(n+1/2) (1 + c) = v(n-1/2) (1 - c) + dt F(x_n) / m + 2 c u,   c = eta dt / (2 m)
    x(n+1) = x(n) + dt v(n+1/2),
which is second order, exact for a free damped particle's steady drift and stable for
dt < 2 / omega_max whatever eta.  Velocities are the half-step ones.

The kernel runs ``nsteps`` steps without returning to Python.  The chain terms are optional
arguments: pass None and numba compiles a version with no bond code at all.  After every step
the neighbour list is checked (see :func:`engine.partition.refresh`) and rebuilt where stale,
so that on return it is valid for the current positions.  It returns a status code:
    0 ok, 1 non-finite value, 2 overlap beyond the limit, 3 speed beyond the limit,
    4 neighbour list too small (grow it, redo the returned rebuild mode, call again).
"""

import math

from numba import njit

from .energy import bond_forces, contact_forces
from .partition import CHECK, FULL, refresh
from .space import strain_and_rate, wrap_particles, wrapped_offset

OK, NONFINITE, OVERLAP, SPEED, LIST_FULL = 0, 1, 2, 3, 4
STATUS_TEXT = {
    NONFINITE: "non-finite positions or velocities",
    OVERLAP: "two disks closer than (1 - numerics.max_overlap) x their contact distance",
    SPEED: "a speed beyond numerics.max_speed x max(rate*Ly, 1)",
}


@njit(cache=True, nogil=True)
def compute_forces(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg, bi, bj, brest, kb, force, close=0.0):
    """All forces of the scene's terms at the current positions; returns the number of pairs
    closer than ``close`` x contact distance."""
    force[:, :] = 0.0
    worst = contact_forces(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg, force, close)
    if bi is not None:
        bond_forces(pos, bi, bj, brest, kb, Lx, Ly, offset, force)
    return worst


@njit(cache=True, nogil=True)
def advance(pos, vel, force, rad, step0, nsteps, dt, mass, eta, kg, Lx, Ly,
            proto_kind, rate, amplitude, affine,
            skin, r_max, ncx, ncy, head, nxt, zone, pi, pj, counts,
            ref_pos, ref_row, ref_strain, cref_pos, cref_row, cref_strain, row_sum, row_cnt, row_dev, disp,
            margin, bi, bj, brest, kb, excl_prev, excl_next,
            close, vmax, plane_rows):
    """Advance from step ``step0`` by ``nsteps``.  Returns (status, steps_done, pairs needed,
    full rebuilds, cross rebuilds, rebuild mode to retry after growing the list)."""
    n = pos.shape[0]
    c = eta * dt / (2.0 * mass)
    a = 1.0 - c
    inv = 1.0 / (1.0 + c)
    dtm = dt / mass
    vmax2 = vmax * vmax
    full = 0
    cross = 0
    for k in range(nsteps):
        t = (step0 + k) * dt
        strain, rnow = strain_and_rate(t, proto_kind, rate, amplitude)
        offset = wrapped_offset(strain, Lx, Ly)
        if counts[0] < 0:
            what, need = refresh(pos, rad, Lx, Ly, offset, strain, skin, r_max, ncx, ncy, head, nxt, zone,
                                 excl_prev, excl_next, pi, pj, counts, ref_pos, ref_row, ref_strain,
                                 cref_pos, cref_row, cref_strain, row_sum, row_cnt, row_dev, disp, margin, plane_rows, FULL)
            if need > pi.shape[0]:
                return LIST_FULL, k, need, full, cross, FULL
            full += 1
        npairs = counts[0] + counts[1]
        worst = compute_forces(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg, bi, bj, brest, kb, force, close)
        if worst > 0:
            return OVERLAP, k, npairs, full, cross, CHECK
        bad = False
        fast = False
        vz2 = 0.0  # largest squared speed of sliding-plane (zone) particles, and of the others
        vb2 = 0.0
        for i in range(n):
            ux = 0.0
            if affine:
                ux = rnow * (pos[i, 1] - 0.5 * Ly)
            vx = (vel[i, 0] * a + dtm * force[i, 0] + 2.0 * c * ux) * inv
            vy = (vel[i, 1] * a + dtm * force[i, 1]) * inv
            vel[i, 0] = vx
            vel[i, 1] = vy
            pos[i, 0] += dt * vx
            pos[i, 1] += dt * vy
            v2 = vx * vx + vy * vy
            if zone[i]:
                vz2 = max(vz2, v2)
            else:
                vb2 = max(vb2, v2)
            if v2 > vmax2:
                fast = True
            if not math.isfinite(v2):
                bad = True
        if bad:
            return NONFINITE, k, npairs, full, cross, CHECK
        if fast:
            return SPEED, k, npairs, full, cross, CHECK
        t2 = (step0 + k + 1) * dt
        strain2, rate2 = strain_and_rate(t2, proto_kind, rate, amplitude)
        offset2 = wrapped_offset(strain2, Lx, Ly)
        wrap_particles(pos, vel, Lx, Ly, offset2, rate2 * Ly)
        # the most a bulk pair / a pair with a plane particle can have changed in this step
        vz = math.sqrt(vz2) * dt
        vb = math.sqrt(vb2) * dt
        margin[0] -= 2.0 * vb
        margin[1] -= vz + max(vz, vb) + abs(rate2) * Ly * dt
        what, need = refresh(pos, rad, Lx, Ly, offset2, strain2, skin, r_max, ncx, ncy, head, nxt, zone,
                             excl_prev, excl_next, pi, pj, counts, ref_pos, ref_row, ref_strain,
                             cref_pos, cref_row, cref_strain, row_sum, row_cnt, row_dev, disp, margin, plane_rows, CHECK)
        if need > pi.shape[0]:
            return LIST_FULL, k + 1, need, full, cross, what
        if what == FULL:
            full += 1
        elif what != CHECK:
            cross += 1
    return OK, nsteps, counts[0] + counts[1], full, cross, CHECK
