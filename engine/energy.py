"""Energy: the force terms of the model, as small pure numba kernels.

Contacts (paper eq. for F_dd): between disks i, j with R_ij < r_i + r_j,
    U = k_g / 2 (r_i + r_j - R_ij)^2,   F_i = k_g (r_i + r_j - R_ij) R_hat_ij.
Chain bonds (paper eq. for F_c): between consecutive beads i, k of a chain,
    U = k_c k_g / 2 (r_i + r_k - R_ik)^2, two-sided (pulls when stretched, pushes when
    compressed), rest length r_i + r_k.
Units: force = energy / length; k_g in force / length.

Force kernels *add* into the ``force`` array they are given (so terms compose); energies and
virials are returned.  The virial is W_ab = sum_pairs r_ij,a F_ij,b with r_ij = r_i - r_j and
F_ij the force on i from j.
"""

import math

from numba import njit

from .space import displacement


@njit(cache=True, nogil=True, inline="always")
def _contact(pos, rad, i, j, Lx, Ly, offset):
    """(dx, dy, overlap distance s = r_i + r_j, squared distance) of one listed pair."""
    dx, dy = displacement(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], Lx, Ly, offset)
    return dx, dy, rad[i] + rad[j], dx * dx + dy * dy


@njit(cache=True, nogil=True)
def contact_forces(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg, force, close=0.0):
    """Add contact forces to ``force``.  Returns how many pairs are closer than
    ``close`` x (r_i + r_j) (the blow-up alarm; 0 disables it)."""
    worst = 0
    for p in range(npairs):
        i = pi[p]
        j = pj[p]
        dx, dy, s, r2 = _contact(pos, rad, i, j, Lx, Ly, offset)
        if r2 < s * s:
            r = math.sqrt(r2)
            if r > 1e-12:
                f = kg * (s - r) / r
            else:
                f = 0.0
            fx = f * dx
            fy = f * dy
            force[i, 0] += fx
            force[i, 1] += fy
            force[j, 0] -= fx
            force[j, 1] -= fy
            if r < close * s:
                worst += 1
    return worst


@njit(cache=True, nogil=True)
def bond_forces(pos, bi, bj, brest, kb, Lx, Ly, offset, force):
    """Add two-sided harmonic bond forces (constant ``kb``, rest lengths ``brest``)."""
    for b in range(bi.shape[0]):
        i = bi[b]
        j = bj[b]
        dx, dy = displacement(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], Lx, Ly, offset)
        r = math.sqrt(dx * dx + dy * dy)
        f = kb * (brest[b] - r) / r
        force[i, 0] += f * dx
        force[i, 1] += f * dy
        force[j, 0] -= f * dx
        force[j, 1] -= f * dy


@njit(cache=True, nogil=True)
def contact_energy(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg):
    e = 0.0
    for p in range(npairs):
        dx, dy, s, r2 = _contact(pos, rad, pi[p], pj[p], Lx, Ly, offset)
        if r2 < s * s:
            d = s - math.sqrt(r2)
            e += 0.5 * kg * d * d
    return e


@njit(cache=True, nogil=True)
def bond_energy(pos, bi, bj, brest, kb, Lx, Ly, offset):
    e = 0.0
    for b in range(bi.shape[0]):
        dx, dy = displacement(pos[bi[b], 0], pos[bi[b], 1], pos[bj[b], 0], pos[bj[b], 1], Lx, Ly, offset)
        d = math.sqrt(dx * dx + dy * dy) - brest[b]
        e += 0.5 * kb * d * d
    return e


@njit(cache=True, nogil=True)
def contact_virial(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg):
    """(W_xx, W_yy, W_xy, W_yx) of the contact forces."""
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    for p in range(npairs):
        dx, dy, s, r2 = _contact(pos, rad, pi[p], pj[p], Lx, Ly, offset)
        if r2 < s * s:
            r = math.sqrt(r2)
            f = kg * (s - r) / r if r > 1e-12 else 0.0
            wxx += dx * f * dx
            wyy += dy * f * dy
            wxy += dx * f * dy
            wyx += dy * f * dx
    return wxx, wyy, wxy, wyx


@njit(cache=True, nogil=True)
def bond_virial(pos, bi, bj, brest, kb, Lx, Ly, offset):
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    for b in range(bi.shape[0]):
        dx, dy = displacement(pos[bi[b], 0], pos[bi[b], 1], pos[bj[b], 0], pos[bj[b], 1], Lx, Ly, offset)
        r = math.sqrt(dx * dx + dy * dy)
        f = kb * (brest[b] - r) / r
        wxx += dx * f * dx
        wyy += dy * f * dy
        wxy += dx * f * dy
        wyx += dy * f * dx
    return wxx, wyy, wxy, wyx
