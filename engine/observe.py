"""Observables: small pure kernels, each called only when a scene asks for it.

Each observable is declared once in ``CATALOGUE`` with its units, long name and the extra
dimensions of one sample; the pipeline turns these declarations into CF attributes.
"""

import math

import numpy as np
from numba import njit

from .energy import bond_energy, bond_virial, contact_energy, contact_virial
from .space import displacement

# name -> (variables: {var: (units, long_name, extra dims)}),  extra dims are named in Result
CATALOGUE = {
    "sigma_xy": {
        "sigma_xy": ("force / length", "shear stress -(1/A) sum_pairs x_ij F_ij,y (virial)", ()),
    },
    "pressure": {
        "pressure": ("force / length", "pressure (1/2A) sum_pairs r_ij . F_ij (virial)", ()),
    },
    "energy": {
        "potential_energy": ("energy", "potential energy of contacts and bonds", ()),
        "kinetic_energy": ("energy", "kinetic energy (1/2) m v^2, lab frame, half-step velocities", ()),
    },
    "velocity_profile": {
        "v_x": ("length / time", "mean flow velocity <v_x> in a slab of height y", ("y",)),
    },
    "f_perp": {
        "f_perp": ("1", "fraction of chain length perpendicular to the flow, sum|dy| / sum|dr|", ("chain",)),
    },
    "chain_com": {
        "chain_x": ("length", "chain centre of mass x (unfolded, wrapped into the box)", ("chain",)),
        "chain_y": ("length", "chain centre of mass y (unfolded, wrapped into the box)", ("chain",)),
    },
    "snapshot": {
        "x": ("length", "particle position x", ("particle",)),
        "y": ("length", "particle position y", ("particle",)),
        "vx": ("length / time", "particle velocity x (half step)", ("particle",)),
        "vy": ("length / time", "particle velocity y (half step)", ("particle",)),
    },
}


@njit(cache=True, nogil=True)
def virial(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg, bi, bj, brest, kb):
    wxx, wyy, wxy, wyx = contact_virial(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg)
    if bi is not None:
        bxx, byy, bxy, byx = bond_virial(pos, bi, bj, brest, kb, Lx, Ly, offset)
        wxx += bxx
        wyy += byy
        wxy += bxy
        wyx += byx
    return wxx, wyy, wxy, wyx


@njit(cache=True, nogil=True)
def potential_energy(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg, bi, bj, brest, kb):
    e = contact_energy(pos, rad, pi, pj, npairs, Lx, Ly, offset, kg)
    if bi is not None:
        e += bond_energy(pos, bi, bj, brest, kb, Lx, Ly, offset)
    return e


@njit(cache=True, nogil=True)
def kinetic(vel, mass):
    """(K, sum m v_x v_y)."""
    k = 0.0
    kxy = 0.0
    for i in range(vel.shape[0]):
        k += 0.5 * mass * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
        kxy += mass * vel[i, 0] * vel[i, 1]
    return k, kxy


@njit(cache=True, nogil=True)
def velocity_profile(pos, vel, Ly, bins, out):
    """Mean v_x in ``bins`` slabs of y; empty slabs are NaN."""
    cnt = np.zeros(bins)
    out[:] = 0.0
    h = Ly / bins
    for i in range(pos.shape[0]):
        b = int(pos[i, 1] / h)
        if b >= bins:
            b = bins - 1
        out[b] += vel[i, 0]
        cnt[b] += 1.0
    for b in range(bins):
        out[b] = out[b] / cnt[b] if cnt[b] > 0 else np.nan


@njit(cache=True, nogil=True)
def chain_orientation(pos, chain_start, chain_len, Lx, Ly, offset, out):
    """f_perp of each chain: sum |dy| / sum |dr| over its bonds."""
    for c in range(chain_start.shape[0]):
        sy = 0.0
        sr = 0.0
        s = chain_start[c]
        for b in range(chain_len[c] - 1):
            i = s + b
            dx, dy = displacement(pos[i + 1, 0], pos[i + 1, 1], pos[i, 0], pos[i, 1], Lx, Ly, offset)
            sy += abs(dy)
            sr += math.sqrt(dx * dx + dy * dy)
        out[c] = sy / sr


@njit(cache=True, nogil=True)
def chain_centre(pos, chain_start, chain_len, Lx, Ly, offset, out_x, out_y):
    """Centre of mass of each chain, unfolded along its bonds (each bond's minimum image is
    taken once, so the offset is applied exactly once per crossing), then wrapped into the box
    (crossing the sliding plane shifts x by the offset)."""
    for c in range(chain_start.shape[0]):
        s = chain_start[c]
        ux = pos[s, 0]
        uy = pos[s, 1]
        sx = ux
        sy = uy
        for b in range(chain_len[c] - 1):
            i = s + b
            dx, dy = displacement(pos[i + 1, 0], pos[i + 1, 1], pos[i, 0], pos[i, 1], Lx, Ly, offset)
            ux += dx
            uy += dy
            sx += ux
            sy += uy
        cx = sx / chain_len[c]
        cy = sy / chain_len[c]
        k = math.floor(cy / Ly)
        cy -= k * Ly
        cx -= k * offset
        cx -= Lx * math.floor(cx / Lx)
        out_x[c] = cx
        out_y[c] = cy
