"""Integration: the leap-frog time loop, one jitted kernel for many steps.

Equation of motion (paper): m dv/dt = F - eta (v - u(y)), with u = 0 for the boundary drive
(damping against the lab frame) and u = rate (y - Ly/2) for the affine drive.  Leap-frog with
the damping at mid-step,
    v(n+1/2) (1 + c) = v(n-1/2) (1 - c) + dt F(x_n) / m + 2 c u,   c = eta dt / (2 m)
    x(n+1) = x(n) + dt v(n+1/2),
which is second order, exact for a free damped particle's steady drift and stable for
dt < 2 / omega_max whatever eta.  Velocities are the half-step ones.

The kernel runs ``nsteps`` steps without returning to Python.  Forces come from the tuples of
the scene's force terms (:mod:`engine.terms`), so numba compiles one version per set of
declared terms, with no code of the absent ones.  Each step first lets terms that change the
bonded structure do so (a bond breaking), then keeps the neighbour list valid (see
:func:`engine.partition.try_refresh`), so that on return it is valid for the current positions.  It
returns a status code of :mod:`engine.status`: OK, NONFINITE, OVERLAP, SPEED, or LIST_FULL
(grow the list, redo the returned rebuild mode, call again).

Threads.  The kernel is compiled twice from one source: :func:`time_loop` on one thread and
:func:`time_loop_threaded` (numba ``parallel=True``; its thread count is numba's, set by the
caller).  Both run the same work in the same units, fixed by the scene and never by the thread
count: the pair term block by block (blocks that write disjoint particles at once, an odd block
after the two even ones beside it; see "Blocks" in :mod:`engine.partition` and
:func:`_pair_forces`), the other terms whole, and the leap-frog step in chunks of
``STEP_CHUNK`` particles whose partial results (the largest speeds, the sum of squared speeds)
are combined in chunk order.  So both give the same bits, on any number of threads.  On threads
the blocks and the chunks are handed out as they are claimed (:mod:`engine.threads`):
a thread that is through its own share takes what the others have not reached, so a core
that runs slower for a while does not hold the other idle at the loop's end.
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .partition import CHECK, FULL, try_refresh, try_refresh_threaded
from .space import strain_and_rate, wrap_one, wrapped_offset
from .status import LIST_FULL, NONFINITE, OK, OVERLAP, SPEED
from .terms import Frame, add_forces, update_topology
from .terms.base import term_forces
from .threads import TWINS, claim, clear, finish, finished, members, taken, threaded, unit

#: pos, vel, force (N, 2) [length, length / time, force]; rad (N,) [length]
Particles = namedtuple("Particles", ["pos", "vel", "force", "rad"])
#: dt [time], mass [mass], eta [mass / time]; box Lx, Ly [length]; protocol (0 steady, 1 cyclic),
#: rate [1 / time], amplitude [1]; affine (bool: damping against the streaming profile);
#: vmax [length / time]: the speed alarm; ramp [time]: a steady run's rate rises from 0 over it
Drive = namedtuple("Drive", ["dt", "mass", "eta", "Lx", "Ly", "protocol", "rate", "amplitude", "affine", "vmax",
                             "ramp"])

#: particles per chunk of the leap-frog step: the unit the threads share.  A constant of the
#: engine (never the thread count), so the combined partial results are the same bits on any
#: number of threads; 2048 particles keep a chunk's arrays (~80 kB) within a core's L2 cache.
CHUNK = 2048
#: particles per chunk of the time loop's leap-frog step.  Over its chunks the loop combines only
#: maxima (the largest speeds: exact in any order) and a sum of squared speeds that it only tests
#: for being finite, so this size changes no result bit (unlike FIRE's sums, which keep
#: ``CHUNK``); 512 gives 8 chunks at N = 4096, enough for two threads to even out a core that
#: runs slower (engine.threads: 0.95-0.96x the two-thread step there against 2048)
STEP_CHUNK = 512


@njit(cache=True, nogil=True)
def _any_nonfinite(vel):
    for i in range(vel.shape[0]):
        if not (math.isfinite(vel[i, 0]) and math.isfinite(vel[i, 1])):
            return True
    return False


@njit(cache=True, nogil=True)
def _pair_block(pair, pos, rad, Lx, Ly, offset, pi, pj, pc, bulk, end, cross, b, force):
    """Add the forces of the pair term (params ``pair``) of block ``b``: its bulk pairs (up to its
    end, before any gap: engine.partition, ``Blocks``), then its plane-part pairs.  Returns the
    alarms raised."""
    a0, a1, c0, c1 = bulk[b], end[b], cross[b], cross[b + 1]
    w = term_forces(pair, Frame(pos, rad, Lx, Ly, offset, pi[a0:a1], pj[a0:a1], pc[a0:a1], a1 - a0), force)
    return w + term_forces(pair, Frame(pos, rad, Lx, Ly, offset, pi[c0:c1], pj[c0:c1], pc[c0:c1], c1 - c0), force)


@njit(cache=True, nogil=True, inline="always")
def block_at(u, nb):
    """The block summed ``u``-th of ``nb``: 0, 2, 1, 4, 3, 6, 5, ..., nb - 2, nb - 3, nb - 1, so
    that each odd block comes after the two even blocks beside it (b - 1 and b + 1, around the
    box), which write the same particles (strips b and b + 1) and must be summed first."""
    if u == 0 or u == nb - 1:
        return u
    k = (u + 1) // 2
    return 2 * k if u % 2 == 1 else 2 * k - 1


def _pair_forces(pair, others, pos, rad, Lx, Ly, offset, nl, force, alarms, claims):
    """Add every term's forces to ``force``: the pair term (params ``pair``) block by block, then
    the pairs that fit no block, then the ``others`` tuple's terms, whole (a pair term among them
    reads ``pi[:counts[0] + counts[1]]``: such a scene's list keeps no gaps,
    engine.packing.neighbor_list).  Each particle's sum
    has one order on any number of threads: its even block's pairs, then its odd block's.  On
    threads the blocks are claimed in the order of :func:`block_at`, an odd block only once the
    two even blocks beside it are done (engine.threads: ``finished``); blocks that write
    disjoint particles run at once, with no barrier between the colours.  ``alarms`` and
    ``claims`` (blocks + 1,) are scratch (the caller allocates them once, outside its steps).
    Returns the alarms raised."""
    pi, pj, pc = nl.pi, nl.pj, nl.pc
    seg_b, end_b, seg_c = nl.blocks.bulk, nl.blocks.end, nl.blocks.cross
    nb = seg_b.shape[0] - 2
    clear(claims, nb)
    team = members(nb)
    for who in prange(team):  # the blocks, each done by the member that claims it (engine.threads)
        left = True
        while left:  # on one thread a single pass, in block_at's order
            left = False
            for s in range(nb):
                b = block_at(unit(who, s, nb, team), nb)
                if taken(claims, b):
                    continue
                if b % 2 == 1 and not (finished(claims, b - 1) and finished(claims, b + 1 if b + 1 < nb else 0)):
                    left = True  # an even block beside it is still being summed: come back to it
                    continue
                if claim(claims, b):
                    alarms[b] = _pair_block(pair, pos, rad, Lx, Ly, offset, pi, pj, pc, seg_b, end_b, seg_c, b,
                                            force)
                    finish(claims, b)
    alarms[nb] = _pair_block(pair, pos, rad, Lx, Ly, offset, pi, pj, pc, seg_b, end_b, seg_c, nb, force)
    worst = add_forces(others, Frame(pos, rad, Lx, Ly, offset, pi, pj, pc, nl.counts[0] + nl.counts[1]), force)
    for b in range(nb + 1):
        worst += alarms[b]
    return worst


#: the force sum on one thread, and on numba's threads
pair_forces = njit(cache=True, nogil=True)(_pair_forces)
pair_forces_threaded = threaded(_pair_forces, "pair_forces_threaded", **TWINS)


@njit(cache=True, nogil=True)
def chunks(n):
    """The number of ``CHUNK``-particle chunks of ``n`` particles."""
    return (n + CHUNK - 1) // CHUNK


@njit(cache=True, nogil=True)
def _leapfrog(pos, vel, force, zone, lo, hi, a, inv, dtm, dt, c2, affine, rnow, Ly, Lx, offset2, image_v):
    """The leap-frog step of particles lo .. hi - 1, zeroing their forces for the next step,
    each particle then wrapped into the box at the new offset (:func:`engine.space.wrap_one`,
    in the same loop: one pass over the particles' arrays instead of two, ~5 % of a step at
    N = 4096 and 65536, the same bits).  Returns (largest squared speed of zone particles, of
    the others, sum of squared speeds), the speeds before the wrap."""
    vz2 = 0.0
    vb2 = 0.0
    tot = 0.0  # not finite if any speed is not
    for i in range(lo, hi):
        ux = 0.0
        if affine:
            ux = rnow * (pos[i, 1] - 0.5 * Ly)
        vx = (vel[i, 0] * a + dtm * force[i, 0] + c2 * ux) * inv
        vy = (vel[i, 1] * a + dtm * force[i, 1]) * inv
        force[i, 0] = 0.0
        force[i, 1] = 0.0
        v2 = vx * vx + vy * vy
        tot += v2
        # selects, not branches: the maxima are exact whatever the order
        z = zone[i]
        vz2 = max(vz2, v2 if z else 0.0)
        vb2 = max(vb2, 0.0 if z else v2)
        x, y, vx = wrap_one(pos[i, 0] + dt * vx, pos[i, 1] + dt * vy, vx, Lx, Ly, offset2, image_v)
        pos[i, 0] = x
        pos[i, 1] = y
        vel[i, 0] = vx
        vel[i, 1] = vy
    return vz2, vb2, tot


def _time_loop(particles, drive, nl, params, pair, others, step0, nsteps):
    """Advance from step ``step0`` by ``nsteps``.  ``params``: every declared term's params (for
    the topology changes); ``pair`` and ``others`` the same split by :func:`engine.terms.split`.
    Returns (status, steps done, pairs needed, full rebuilds, cross rebuilds, rebuild mode to
    retry after growing the list)."""
    pos, vel, force, rad = particles
    dt, mass, eta, Lx, Ly = drive.dt, drive.mass, drive.eta, drive.Lx, drive.Ly
    counts = nl.counts
    margin = nl.margin
    zone = nl.zone
    n = pos.shape[0]
    nchunks = (n + STEP_CHUNK - 1) // STEP_CHUNK
    alarms = np.zeros(nl.blocks.bulk.shape[0] - 1, dtype=np.int64)
    claims = np.empty(nl.blocks.bulk.shape[0] - 1, dtype=np.int64)  # the force blocks'
    parts = np.zeros((nchunks, 3))
    flags = np.empty(nchunks, dtype=np.int64)  # the chunks' claims
    c = eta * dt / (2.0 * mass)
    a = 1.0 - c
    inv = 1.0 / (1.0 + c)
    dtm = dt / mass
    c2 = 2.0 * c
    affine = drive.affine
    vmax2 = drive.vmax * drive.vmax
    full = 0
    cross = 0
    for i in range(n):  # the leap-frog loop zeroes the forces it has used
        force[i, 0] = 0.0
        force[i, 1] = 0.0
    for k in range(nsteps):
        t = (step0 + k) * dt
        strain, rnow = strain_and_rate(t, drive.protocol, drive.rate, drive.amplitude, drive.ramp)
        offset = wrapped_offset(strain, Lx, Ly)
        if update_topology(params, Frame(pos, rad, Lx, Ly, offset, nl.pi, nl.pj, nl.pc, 0)) > 0:
            counts[0] = -1  # the bonded structure changed: rebuild the list with the new exclusions
        if counts[0] < 0:
            what, need = try_refresh(nl, pos, rad, Lx, Ly, offset, strain, FULL)
            if need > nl.pi.shape[0]:
                return LIST_FULL, k, need, full, cross, FULL
            full += 1
        npairs = counts[0] + counts[1]
        worst = pair_forces(pair, others, pos, rad, Lx, Ly, offset, nl, force, alarms, claims)
        if worst > 0:
            return OVERLAP, k, npairs, full, cross, CHECK
        t2 = (step0 + k + 1) * dt
        strain2, rate2 = strain_and_rate(t2, drive.protocol, drive.rate, drive.amplitude, drive.ramp)
        offset2 = wrapped_offset(strain2, Lx, Ly)
        image_v = rate2 * Ly
        clear(flags, nchunks)
        team = members(nchunks)
        for who in prange(team):  # the chunks, each done by the member that claims it (engine.threads)
            for s in range(nchunks):
                q = unit(who, s, nchunks, team)
                if claim(flags, q):
                    lo = q * STEP_CHUNK
                    hi = min(lo + STEP_CHUNK, n)
                    vz2, vb2, tot = _leapfrog(pos, vel, force, zone, lo, hi, a, inv, dtm, dt, c2, affine, rnow, Ly,
                                              Lx, offset2, image_v)
                    parts[q, 0] = vz2
                    parts[q, 1] = vb2
                    parts[q, 2] = tot
        vz2 = 0.0  # largest squared speed of sliding-plane (zone) particles, and of the others
        vb2 = 0.0
        tot = 0.0  # sum of the squared speeds, in chunk order: not finite if any is not
        for q in range(nchunks):
            vz2 = max(vz2, parts[q, 0])
            vb2 = max(vb2, parts[q, 1])
            tot += parts[q, 2]
        if not math.isfinite(tot):  # a non-finite speed, or finite ones whose sum overflows
            return (NONFINITE if _any_nonfinite(vel) else SPEED), k, npairs, full, cross, CHECK
        if max(vz2, vb2) > vmax2:
            return SPEED, k, npairs, full, cross, CHECK
        # the most a bulk pair / a pair with a plane particle can have changed in this step
        vz = math.sqrt(vz2) * dt
        vb = math.sqrt(vb2) * dt
        margin[0] -= 2.0 * vb
        margin[1] -= vz + max(vz, vb) + abs(rate2) * Ly * dt
        what, need = try_refresh(nl, pos, rad, Lx, Ly, offset2, strain2, CHECK)
        if need > nl.pi.shape[0]:
            return LIST_FULL, k + 1, need, full, cross, what
        if what == FULL:
            full += 1
        elif what != CHECK:
            cross += 1
    return OK, nsteps, counts[0] + counts[1], full, cross, CHECK


#: the time loop on one thread
time_loop = njit(cache=True, nogil=True)(_time_loop)
#: the same loop, its blocks and chunks shared by numba's threads (``numba.set_num_threads``)
time_loop_threaded = threaded(_time_loop, "time_loop_threaded", pair_forces=pair_forces_threaded,
                              try_refresh=try_refresh_threaded, **TWINS)


def ahead():
    """The time loop's helpers every kernel set calls, with the argument types the loop passes
    (as :func:`engine.partition.ahead`): the leap-frog step (its wrap inlined), the strain."""
    import numba

    a2, mask, x, k, flag = (numba.typeof(v) for v in (np.zeros((1, 2)), np.zeros(1, dtype=np.bool_), 0.0,
                                                      np.int64(0), True))
    return [("leapfrog", _leapfrog, (a2, a2, a2, mask, k, k, x, x, x, x, x, flag, x, x, x, x, x)),
            ("strain_and_rate", strain_and_rate, (x, k, x, x, x)),
            ("wrapped_offset", wrapped_offset, (x, x, x)),
            ("any_nonfinite", _any_nonfinite, (a2,)),
            ("chunks", chunks, (k,))]
