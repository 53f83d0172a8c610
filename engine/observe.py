"""Observables of the sheared packing: one declaration each, measured only when a scene asks.

Each ``SHEARED.declare(Observable(...))`` below is the whole of an observable: its variables with
units and long names, what it needs, its layout in datasets and its measuring function (which
calls the small pure kernels of this module or the force terms' sums).  Cadences are in strain
(accumulated |strain| for cyclic runs).  The model passed to ``measure`` is
:class:`engine.sheared.ShearedPacking` at a sample step, with a valid neighbour list.
"""

import math

import numpy as np
from numba import njit

from . import terms
from .catalogue import PER_PARTICLE, PROFILE, Catalogue, Observable, Variable
from .sampling import ProfileSampling, Sampling, StressSampling
from .scene import Observables
from .space import displacement

#: the sheared packing's observables; each declaration below declares its field of the scene's
#: ``observables`` table (:class:`engine.scene.Observables`)
SHEARED = Catalogue("sheared_packing", unit="strain", table=Observables)


# -- kernels ----------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def kinetic(vel, mass):
    """(K, sum m v_x v_y) of half-step velocities vel (N, 2) [energy]."""
    k = 0.0
    kxy = 0.0
    for i in range(vel.shape[0]):
        k += 0.5 * mass * (vel[i, 0] ** 2 + vel[i, 1] ** 2)
        kxy += mass * vel[i, 0] * vel[i, 1]
    return k, kxy


@njit(cache=True, nogil=True)
def velocity_profile(pos, vel, Ly, bins, out):
    """Mean v_x [length / time] in ``bins`` slabs of y into out (bins,); empty slabs are NaN."""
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
    """f_perp of each chain into out (chains,): sum |dy| / sum |dr| over its bonds."""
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
    """Centre of mass of each chain [length], unfolded along its bonds (each bond's minimum image
    is taken once, so the offset is applied exactly once per crossing), then wrapped into the box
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


# -- declarations -----------------------------------------------------------------------------


def _virial(m, shared):
    if "virial" not in shared:
        shared["virial"] = terms.virial(m.params, m.frame())
    return shared["virial"]


def _sigma_xy(m, spec, shared):
    wxx, wyy, wxy, wyx = _virial(m, shared)
    area = m.Lx * m.Ly
    sxy = -wxy / area
    if spec.kinetic:
        sxy -= kinetic(m.vel, m.scene.mass)[1] / area
    return {"sigma_xy": np.array(sxy)}


SHEARED.declare(Observable(
    "sigma_xy", "shear stress from the virial of every force term (kinetic part optional)",
    (Variable("sigma_xy", "force / length", "shear stress -(1/A) sum_pairs x_ij F_ij,y (virial)",
              symbol=r"$\sigma_{xy}$"),),
    _sigma_xy, sampling=StressSampling, default=StressSampling(every=0.01),
    warm_up=StressSampling(every=0.01, kinetic=True)))


def _pressure(m, spec, shared):
    wxx, wyy, wxy, wyx = _virial(m, shared)
    return {"pressure": np.array((wxx + wyy) / (2.0 * m.Lx * m.Ly))}


SHEARED.declare(Observable(
    "pressure", "pressure from the virial",
    (Variable("pressure", "force / length", "pressure (1/2A) sum_pairs r_ij . F_ij (virial)", symbol="P"),), _pressure))


def _energy(m, spec, shared):
    return {"potential_energy": np.array(terms.potential_energy(m.params, m.frame())),
            "kinetic_energy": np.array(kinetic(m.vel, m.scene.mass)[0])}


SHEARED.declare(Observable(
    "energy", "potential energy of every force term, and kinetic energy",
    (Variable("potential_energy", "energy", "potential energy of contacts and bonds"),
     Variable("kinetic_energy", "energy", "kinetic energy (1/2) m v^2, lab frame, half-step velocities")),
    _energy))


def _profile(m, spec, shared):
    out = np.empty(spec.bins)
    velocity_profile(m.pos, m.vel, m.Ly, spec.bins, out)
    return {"v_x": out}


def _profile_coords(m, spec):
    return {"y": ((np.arange(spec.bins) + 0.5) * m.Ly / spec.bins, "length", "height of the slab centre")}


SHEARED.declare(Observable(
    "velocity_profile", "flow profile <v_x>(y) in equal slabs",
    (Variable("v_x", "length / time", "mean flow velocity <v_x> in a slab of height y", ("y",), r"$v_x$"),),
    _profile, sampling=ProfileSampling, layout=PROFILE, coords=_profile_coords,
    warm_up=ProfileSampling(every=0.01, bins=4)))


def _f_perp(m, spec, shared):
    t = m.topology
    out = np.empty(t.chain_start.size)
    chain_orientation(m.pos, t.chain_start, t.chain_len, m.Lx, m.Ly, m.offset(), out)
    return {"f_perp": out}


SHEARED.declare(Observable(
    "f_perp", "fraction of each chain's length perpendicular to the flow",
    (Variable("f_perp", "1", "fraction of chain length perpendicular to the flow, sum|dy| / sum|dr|", ("chain",),
              r"$f_\perp$"),),
    _f_perp, needs=("bonds",)))


def _chain_com(m, spec, shared):
    t = m.topology
    ox = np.empty(t.chain_start.size)
    oy = np.empty(t.chain_start.size)
    chain_centre(m.pos, t.chain_start, t.chain_len, m.Lx, m.Ly, m.offset(), ox, oy)
    return {"chain_x": ox, "chain_y": oy}


SHEARED.declare(Observable(
    "chain_com", "centre of mass of each chain",
    (Variable("chain_x", "length", "chain centre of mass x (unfolded, wrapped into the box)", ("chain",)),
     Variable("chain_y", "length", "chain centre of mass y (unfolded, wrapped into the box)", ("chain",))),
    _chain_com, needs=("bonds",)))


def _snapshot(m, spec, shared):
    return {"x": m.pos[:, 0].copy(), "y": m.pos[:, 1].copy(), "vx": m.vel[:, 0].copy(), "vy": m.vel[:, 1].copy()}


SHEARED.declare(Observable(
    "snapshot", "every particle's position and velocity",
    (Variable("x", "length", "particle position x", ("particle",)),
     Variable("y", "length", "particle position y", ("particle",)),
     Variable("vx", "length / time", "particle velocity x (half step)", ("particle",)),
     Variable("vy", "length / time", "particle velocity y (half step)", ("particle",))),
    _snapshot, layout=PER_PARTICLE, warm_up=Sampling(at=(0.0,))))


def _broken(m, spec, shared):
    t = m.topology
    out = np.zeros(t.chain_start.size)
    first = 0
    for c, L in enumerate(t.chain_len):  # bonds are stored chain by chain, L - 1 each
        out[c] = float((t.alive[first:first + L - 1] == 0).sum())
        first += L - 1
    return {"broken_bonds": out}


SHEARED.declare(Observable(
    "broken_bonds", "number of broken bonds of each chain (scenes with chains.break_strain)",
    (Variable("broken_bonds", "1", "number of broken bonds of the chain", ("chain",)),),
    _broken, needs=("bond_breaking",), additive=True))
