"""Bending rigidity of the chains: a harmonic angle term on consecutive bonds.

For every bead b with chain neighbours a and c (u = r_b - r_a, w = r_c - r_b, minimum image),
the turning angle psi = atan2(u x w, u . w) (0 for a straight chain; pi - psi is the bead angle
a-b-c) costs
    U = kappa_b / 2 psi^2,     kappa_b = chains.bending * k_g * b^2,
with b = 2 * chains.bead_radius, the bonds' rest length.  ``chains.bending`` is dimensionless,
like ``chains.stiffness`` (k_c): a one-bead transverse kink delta of a straight chain costs
(16 bending k_g) delta^2 / 2, so bending = 1/16 makes a bead as stiff sideways as one contact.
The same potential is LAMMPS' ``angle_style harmonic`` with K = kappa_b / 2 and theta0 = 180.
Forces, from dpsi/dr_c = (-w_y, w_x)/|w|^2 and dpsi/dr_a = (-u_y, u_x)/|u|^2 (and
dpsi/dr_b = -(both)), are smooth through the straight chain.  An angle with a broken bond
(:mod:`engine.terms.breaking`) adds nothing.

Stability: at the straight chain the Hessian of one angle is (kappa_b / b^2) v v^T with
v = (1, -2, 1) on the transverse displacements, so a bead inside a chain (centre of one angle,
end of two) has a Gershgorin row sum 16 kappa_b / b^2 (exact for the zigzag mode of a long
chain); as a share of sum_s k_s that is 8 kappa_b / b^2 = 8 bending k_g.  Bent chains add terms
of order kappa_b |psi| / b^2, which the bound's safety factor (numerics.dt_safety) covers for
the angles a sheared packing reaches; tests check it against the integrator.

Default off (bending = 0): the paper's chains are flexible, its k_c a bond (stretching)
stiffness.  Declared when the scene has chains and bending > 0.
"""

import math
from collections import namedtuple

from numba import njit

from ..space import displacement
from ..fields import Declared, require
from .base import BEAD, Term, register

#: ia, ib, ic (angles,) bead indices (ib the centre); ab, bc (angles,) indices of its two bonds;
#: kappa [energy]: kappa_b; alive (bonds,) the bonds' flags (0: broken)
AngleParams = namedtuple("AngleParams", ["ia", "ib", "ic", "ab", "bc", "kappa", "alive"])


@njit(cache=True, nogil=True, inline="always")
def _angle(ap, fr, k):
    """(a, b, c, ux, uy, wx, wy, psi) of angle k."""
    a = ap.ia[k]
    b = ap.ib[k]
    c = ap.ic[k]
    ux, uy = displacement(fr.pos[b, 0], fr.pos[b, 1], fr.pos[a, 0], fr.pos[a, 1], fr.Lx, fr.Ly, fr.offset)
    wx, wy = displacement(fr.pos[c, 0], fr.pos[c, 1], fr.pos[b, 0], fr.pos[b, 1], fr.Lx, fr.Ly, fr.offset)
    psi = math.atan2(ux * wy - uy * wx, ux * wx + uy * wy)
    return a, b, c, ux, uy, wx, wy, psi


@njit(cache=True, nogil=True, inline="always")
def _angle_forces(ap, ux, uy, wx, wy, psi):
    """Forces on the end beads a and c (the centre takes minus their sum)."""
    g = -ap.kappa * psi
    u2 = ux * ux + uy * uy
    w2 = wx * wx + wy * wy
    fax = g * (-uy) / u2
    fay = g * ux / u2
    fcx = g * (-wy) / w2
    fcy = g * wx / w2
    return fax, fay, fcx, fcy


@njit(cache=True, nogil=True)
def forces(ap, fr, force):
    """Add the bending forces to ``force``; raises no alarm (returns 0)."""
    for k in range(ap.ia.shape[0]):
        if not (ap.alive[ap.ab[k]] and ap.alive[ap.bc[k]]):
            continue
        a, b, c, ux, uy, wx, wy, psi = _angle(ap, fr, k)
        fax, fay, fcx, fcy = _angle_forces(ap, ux, uy, wx, wy, psi)
        force[a, 0] += fax
        force[a, 1] += fay
        force[c, 0] += fcx
        force[c, 1] += fcy
        force[b, 0] -= fax + fcx
        force[b, 1] -= fay + fcy
    return 0


@njit(cache=True, nogil=True)
def energy(ap, fr):
    e = 0.0
    for k in range(ap.ia.shape[0]):
        if not (ap.alive[ap.ab[k]] and ap.alive[ap.bc[k]]):
            continue
        psi = _angle(ap, fr, k)[7]
        e += 0.5 * ap.kappa * psi * psi
    return e


@njit(cache=True, nogil=True)
def virial(ap, fr):
    """sum_k (r_k - r_b)_a F_k,b over each angle's beads: -u F_a + w F_c."""
    wxx = 0.0
    wyy = 0.0
    wxy = 0.0
    wyx = 0.0
    for k in range(ap.ia.shape[0]):
        if not (ap.alive[ap.ab[k]] and ap.alive[ap.bc[k]]):
            continue
        a, b, c, ux, uy, wx, wy, psi = _angle(ap, fr, k)
        fax, fay, fcx, fcy = _angle_forces(ap, ux, uy, wx, wy, psi)
        wxx += -ux * fax + wx * fcx
        wyy += -uy * fay + wy * fcy
        wxy += -ux * fay + wx * fcy
        wyx += -uy * fax + wy * fcx
    return wxx, wyy, wxy, wyx


def kappa(scene):
    """kappa_b [energy] of a scene's chains."""
    ch = scene.chains
    b = 2.0 * ch.bead_radius
    return ch.bending * scene.contact_stiffness * b * b


class Bending(Term):
    name = "bending"
    order = 30
    switch = "chains.bending"
    params_class = AngleParams
    forces = forces
    energy = energy
    virial = virial
    axes = {"chain_bending": ("chains.bending", "1", "bending rigidity kappa_b / (k_g b^2)")}
    example = {"chains.bending": 0.3}
    fields = {"chains": (Declared(
        "bending", float, 0.0,
        """bending rigidity, dimensionless: a harmonic angle term kappa_b / 2 psi^2 on the turning
        angle psi between consecutive bonds, kappa_b = bending k_g b^2 (b = 2 bead_radius).
        Default 0 (off): the paper's chains are flexible and its k_c is a stretching stiffness.
        A bead's sideways stiffness is 16 bending k_g, so 1/16 matches one contact.""",
        check=lambda v, chains: require(v >= 0, "bending", v, "must be >= 0",
                                        "use 0 for flexible chains (the paper), e.g. 0.1 for semiflexible ones")),)}

    def declared(self, scene):
        return scene.chains.active and scene.chains.bending > 0

    def params(self, scene, topology, alarms=True):
        a = topology.angles
        return AngleParams(a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy(), a[:, 3].copy(), a[:, 4].copy(),
                           float(kappa(scene)), topology.alive)

    def stiffness(self, scene):
        b = 2.0 * scene.chains.bead_radius
        return {BEAD: 8.0 * kappa(scene) / (b * b)}

    def lammps(self, scene, types):
        # angle_style harmonic: E = K (theta - 180)^2 with K = kappa_b / 2, over the data file's angles
        return {"styles": ["angle_style harmonic"], "coeffs": [f"angle_coeff 1 {kappa(scene) / 2.0!r} 180.0"],
                "angles": True}


register(Bending())
