"""Chain bonds: harmonic springs between consecutive beads of a chain (paper eq. for F_c).

Between bonded beads i, k,
    U = k_c k_g / 2 (r_i + r_k - R_ik)^2,
two-sided (pulls when stretched, pushes when compressed) about the rest length r_i + r_k.
Units: k_b = k_c k_g [force / length] (``chains.stiffness`` is the dimensionless k_c).  Declared
when the scene has chains.  Bonds whose ``alive`` flag is 0 (broken, see
:mod:`engine.terms.breaking`) add nothing.
"""

import math
from collections import namedtuple

from numba import njit

from ..space import displacement
from .base import BEAD, Term, register

#: bi, bj (bonds,) bead indices; rest (bonds,) rest lengths [length]; kb [force / length];
#: alive (bonds,) uint8, 0 for a broken bond
BondParams = namedtuple("BondParams", ["bi", "bj", "rest", "kb", "alive"])


@njit(cache=True, nogil=True, inline="always")
def _bond(bp, fr, b):
    i = bp.bi[b]
    j = bp.bj[b]
    dx, dy = displacement(fr.pos[i, 0], fr.pos[i, 1], fr.pos[j, 0], fr.pos[j, 1], fr.Lx, fr.Ly, fr.offset)
    return i, j, dx, dy


@njit(cache=True, nogil=True)
def forces(bp, fr, force):
    """Add the bond forces to ``force``; raises no alarm (returns 0)."""
    kb = bp.kb
    for b in range(bp.bi.shape[0]):
        if not bp.alive[b]:
            continue
        i, j, dx, dy = _bond(bp, fr, b)
        r = math.sqrt(dx * dx + dy * dy)
        f = kb * (bp.rest[b] - r) / r
        force[i, 0] += f * dx
        force[i, 1] += f * dy
        force[j, 0] -= f * dx
        force[j, 1] -= f * dy
    return 0


@njit(cache=True, nogil=True)
def energy(bp, fr):
    e = 0.0
    for b in range(bp.bi.shape[0]):
        if not bp.alive[b]:
            continue
        i, j, dx, dy = _bond(bp, fr, b)
        d = math.sqrt(dx * dx + dy * dy) - bp.rest[b]
        e += 0.5 * bp.kb * d * d
    return e


@njit(cache=True, nogil=True)
def virial(bp, fr):
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    for b in range(bp.bi.shape[0]):
        if not bp.alive[b]:
            continue
        i, j, dx, dy = _bond(bp, fr, b)
        r = math.sqrt(dx * dx + dy * dy)
        f = bp.kb * (bp.rest[b] - r) / r
        wxx += dx * f * dx
        wyy += dy * f * dy
        wxy += dx * f * dy
        wyx += dy * f * dx
    return wxx, wyy, wxy, wyx


class Bonds(Term):
    name = "bonds"
    order = 20
    switch = "chains.count"
    params_class = BondParams
    forces = forces
    energy = energy
    virial = virial

    def declared(self, scene):
        return scene.chains.active

    def params(self, scene, topology, alarms=True):
        return BondParams(topology.bi, topology.bj, topology.rest, float(scene.chains.stiffness * scene.contact_stiffness),
                          topology.alive)

    def stiffness(self, scene):
        # two bonds per bead (exact for an infinite chain's highest mode); with bonded contacts
        # on, each compressed bond also carries the contact spring k_g
        ch = scene.chains
        kb = ch.stiffness * scene.contact_stiffness + (scene.contact_stiffness if ch.bonded_contacts else 0.0)
        return {BEAD: 2.0 * kb}

    def lammps(self, scene, types):
        # bond_style harmonic: E = K (r - r0)^2 with K = k_c k_g / 2, r0 = r_i + r_k; directly bonded
        # beads feel no contact unless chains.bonded_contacts (special_bonds lj 0.0 1.0 1.0)
        ch, kg = scene.chains, scene.contact_stiffness
        if not len(types.rests):
            return {"styles": [], "coeffs": []}
        kb = ch.stiffness * kg
        coeffs = [f"bond_coeff {t + 1} {kb / 2.0!r} {float(r0)!r}" for t, r0 in enumerate(types.rests)]
        coeffs.append("special_bonds lj 1.0 1.0 1.0" if ch.bonded_contacts else "special_bonds lj 0.0 1.0 1.0")
        reach = max(3.0 * float(max(types.rests)), 2.0 * float(max(types.radii)) + scene.numerics.skin)
        coeffs.append(f"comm_modify cutoff {reach!r}")
        return {"styles": ["bond_style harmonic"], "coeffs": coeffs}


register(Bonds())
