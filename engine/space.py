"""Space: the sheared periodic box (Lees-Edwards boundary conditions).

The box is [0, Lx) x [0, Ly), periodic in x; in y the images above slide by ``offset`` in +x
(and the images below by -offset).  Flow is along x, the gradient along y.  ``offset`` is
strain * Ly wrapped modulo Lx, so long runs lose no precision.
All functions are small pure numba kernels.
"""

import math

from numba import njit


@njit(cache=True, nogil=True)
def wrapped_offset(strain, Lx, Ly):
    """Image offset (length) for a strain: strain * Ly modulo Lx, in [0, Lx)."""
    d = strain * Ly
    return d - Lx * math.floor(d / Lx)


@njit(cache=True, nogil=True)
def displacement(xi, yi, xj, yj, Lx, Ly, offset):
    """Minimum-image vector r_i - r_j under Lees-Edwards boundaries (inputs in the box).

    Conditional subtractions instead of floor(): this is the innermost operation of every
    pair loop, and it is measurably faster."""
    dx = xi - xj
    dy = yi - yj
    if dy > 0.5 * Ly:
        dy -= Ly
        dx -= offset
    elif dy < -0.5 * Ly:
        dy += Ly
        dx += offset
    while dx > 0.5 * Lx:
        dx -= Lx
    while dx < -0.5 * Lx:
        dx += Lx
    return dx, dy


@njit(cache=True, nogil=True, inline="always")
def wrap_one(x, y, vx, Lx, Ly, offset, image_velocity):
    """One particle's position (x, y) and velocity v_x folded back into the box; returns the new
    (x, y, v_x).  A particle leaving through the top re-enters at the bottom shifted by -offset
    in x and -image_velocity in v_x (and the reverse at the bottom); ``image_velocity`` is
    rate * Ly, the velocity of the images above relative to the box.  Inlined into the loops
    that call it (the leap-frog step folds it into its own loop)."""
    if y >= Ly:
        y = y - Ly
        x -= offset
        vx -= image_velocity
    elif y < 0.0:
        y = y + Ly
        x += offset
        vx += image_velocity
    if not (0.0 <= x < Lx):  # most particles stay in the box: no division for them
        x -= Lx * math.floor(x / Lx)
        if x >= Lx:  # round-off of a tiny negative x
            x -= Lx
    if y >= Ly:
        y -= Ly
    return x, y, vx


@njit(cache=True, nogil=True)
def wrap_range(pos, vel, lo, hi, Lx, Ly, offset, image_velocity):
    """Fold particles lo .. hi - 1 back into the box (:func:`wrap_one`).  (One call per range,
    not per particle: a call passing arrays costs numba reference counting, ~6x this loop's
    time per particle.)"""
    for i in range(lo, hi):
        x, y, vx = wrap_one(pos[i, 0], pos[i, 1], vel[i, 0], Lx, Ly, offset, image_velocity)
        pos[i, 0] = x
        pos[i, 1] = y
        vel[i, 0] = vx


@njit(cache=True, nogil=True)
def wrap_particles(pos, vel, Lx, Ly, offset, image_velocity):
    """Fold every particle back into the box (:func:`wrap_range`)."""
    wrap_range(pos, vel, 0, pos.shape[0], Lx, Ly, offset, image_velocity)


@njit(cache=True, nogil=True)
def strain_and_rate(t, kind, rate, amplitude, ramp):
    """Strain and strain rate at time t.  kind 0: steady, the rate rising linearly from 0 over
    the first ``ramp`` [time] (0: at ``rate`` from the first step; the strain then lags
    ``rate * ramp / 2`` behind ``rate * t``); kind 1: triangular wave 0 -> +A -> -A -> 0 of
    amplitude A at |rate| (``ramp`` unused)."""
    if kind == 0:
        if t < ramp:
            return 0.5 * rate * t * t / ramp, rate * t / ramp
        return rate * t - 0.5 * rate * ramp, rate  # ramp 0: rate * t, bit for bit
    period = 4.0 * amplitude / rate
    s = (t - period * math.floor(t / period)) * rate
    if s < amplitude:
        return s, rate
    if s < 3.0 * amplitude:
        return 2.0 * amplitude - s, -rate
    return s - 4.0 * amplitude, rate
