"""Contacts: the harmonic repulsion between overlapping disks (paper eq. for F_dd).

Between disks i, j with R_ij < r_i + r_j,
    U = k_g / 2 (r_i + r_j - R_ij)^2,   F_i = k_g (r_i + r_j - R_ij) R_hat_ij.
Units: k_g [force / length], lengths in small-disk radii.  Every scene declares it.  Pairs come
from the neighbour list (``frame.pi/pj[:npairs]``, with their contact distances r_i + r_j in
``frame.pc``); pairs beyond contact add nothing.

Alarm: a pair closer than ``close`` x (r_i + r_j) counts as a blow-up (0 disables the alarm;
the scene's ``numerics.max_overlap`` sets ``close = 1 - max_overlap``).
"""

import math
from collections import namedtuple

from numba import njit

from ..space import displacement
from .base import BEAD, MONOMER, Term, register

#: kg [force / length]: contact stiffness; close [1]: alarm fraction of the contact distance
ContactParams = namedtuple("ContactParams", ["kg", "close"])


@njit(cache=True, nogil=True, inline="always")
def _pair(pos, pc, pi, pj, p, Lx, Ly, offset):
    """(i, j, dx, dy, contact distance s = r_i + r_j, squared distance) of listed pair ``p``."""
    i = pi[p]
    j = pj[p]
    dx, dy = displacement(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], Lx, Ly, offset)
    return i, j, dx, dy, pc[p], dx * dx + dy * dy


@njit(cache=True, nogil=True)
def forces(cp, fr, force):
    """Add contact forces to ``force``; returns how many pairs are closer than close x (r_i + r_j)."""
    kg = cp.kg
    close = cp.close
    pos, rad, Lx, Ly, offset, pi, pj, pc, npairs = fr  # locals: the loop touches no tuple fields
    worst = 0
    for p in range(npairs):
        i, j, dx, dy, s, r2 = _pair(pos, pc, pi, pj, p, Lx, Ly, offset)
        # no branch on contact: ~20% of listed pairs are not in contact, and a mispredicted
        # branch costs more than their sqrt.  They add f = +0.0, which leaves every force bit
        # as it is (x + 0.0 == x, and +0.0 stays +0.0), so results equal the branching loop's.
        r = math.sqrt(r2)
        if r > 1e-12:
            f = kg * max(s - r, 0.0) / r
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
def energy(cp, fr):
    pos, rad, Lx, Ly, offset, pi, pj, pc, npairs = fr
    e = 0.0
    for p in range(npairs):
        i, j, dx, dy, s, r2 = _pair(pos, pc, pi, pj, p, Lx, Ly, offset)
        if r2 < s * s:
            d = s - math.sqrt(r2)
            e += 0.5 * cp.kg * d * d
    return e


@njit(cache=True, nogil=True)
def virial(cp, fr):
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    pos, rad, Lx, Ly, offset, pi, pj, pc, npairs = fr
    for p in range(npairs):
        i, j, dx, dy, s, r2 = _pair(pos, pc, pi, pj, p, Lx, Ly, offset)
        if r2 < s * s:
            r = math.sqrt(r2)
            f = cp.kg * (s - r) / r if r > 1e-12 else 0.0
            wxx += dx * f * dx
            wyy += dy * f * dy
            wxy += dx * f * dy
            wyx += dy * f * dx
    return wxx, wyy, wxy, wyx


class Contacts(Term):
    name = "contacts"
    order = 0
    switch = "contact_stiffness"
    params_class = ContactParams
    pairwise = True
    forces = forces
    energy = energy
    virial = virial

    def declared(self, scene):
        return True

    def params(self, scene, topology, alarms=True):
        return ContactParams(float(scene.contact_stiffness), 1.0 - scene.numerics.max_overlap if alarms else 0.0)

    def stiffness(self, scene):
        # z contacts per disk (numerics.z_contact); a chain bead has two bonded neighbours among
        # them, and directly bonded beads feel no contact unless chains.bonded_contacts
        kg = scene.contact_stiffness
        z = scene.numerics.z_contact
        return {MONOMER: z * kg, BEAD: max(z - 2, 0) * kg}

    def lammps(self, scene, types):
        # pair_style harmonic/cut: E = K (r_c - r)^2 with K = k_g / 2, r_c = r_i + r_j
        kg = scene.contact_stiffness
        coeffs = ["pair_style harmonic/cut"]
        for a, ra in enumerate(types.radii):
            for b, rb in enumerate(types.radii):
                if b >= a:
                    coeffs.append(f"pair_coeff {a + 1} {b + 1} {kg / 2.0!r} {float(ra + rb)!r}")
        return {"styles": [], "coeffs": coeffs}


register(Contacts())
