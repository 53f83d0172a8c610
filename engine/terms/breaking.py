"""Breakable bonds: a chain bond breaks, permanently, when stretched beyond a threshold strain.

Before every force evaluation each intact bond of rest length r0 is tested; when its length
exceeds (1 + chains.break_strain) r0 it breaks: its ``alive`` flag drops to 0 (the bond and the
angles on it add nothing from then on) and the two beads stop being excluded from each other's
contacts -- they are ordinary disks to each other, a distance (1 + break_strain) r0 > r_i + r_j
apart, so no contact force jumps in.  The neighbour list is then rebuilt.  Like LAMMPS'
``fix bond/break``, this is a rule on the topology, not a force: it adds no force, energy or
virial of its own, and only removes stiffness, so it adds nothing to the stability bound.

Why: the paper notes that in granular-chain experiments the stress drop after the peak comes
from chains breaking, which its model does not permit.  Default off (``break_strain`` unset).
The threshold is a strain of the bond (dimensionless): 0.1 breaks a bond stretched by 10 %.
Preparation (FIRE) never breaks bonds, so every threshold starts from the same packing.
The broken bonds travel with checkpoints (``alive`` and the exclusions), so a resumed run
breaks the same bonds at the same steps.  Chain observables (f_perp, centre of mass) still
follow the original bead sequence of a broken chain.
"""

from collections import namedtuple
from typing import Optional

from numba import njit

from ..fields import Declared, require
from .base import Term, register
from .bonds import _bond

#: bi, bj (bonds,) bead indices; rest (bonds,) rest lengths [length]; limit [1]: 1 + break
#: strain; alive (bonds,) uint8 flags, shared with the bond and bending terms; excl_prev,
#: excl_next (N,) the neighbour list's exclusions (or None), updated when a bond breaks
BreakParams = namedtuple("BreakParams", ["bi", "bj", "rest", "limit", "alive", "excl_prev", "excl_next"])


@njit(cache=True, nogil=True)
def _release(excl_prev, excl_next, i, j):
    """Beads i, j (bond i -> j) are no longer bonded: let them meet as disks."""
    if excl_prev is not None:
        excl_next[i] = -1
        excl_prev[j] = -1


@njit(cache=True, nogil=True)
def topology(bp, fr):
    """Break every intact bond longer than limit x rest; returns how many broke."""
    broke = 0
    for b in range(bp.bi.shape[0]):
        if not bp.alive[b]:
            continue
        i, j, dx, dy = _bond(bp, fr, b)  # the bond vector as the bond force sees it
        lim = bp.limit * bp.rest[b]
        if dx * dx + dy * dy > lim * lim:
            bp.alive[b] = 0
            _release(bp.excl_prev, bp.excl_next, i, j)
            broke += 1
    return broke


class BondBreaking(Term):
    name = "bond_breaking"
    order = 10  # before the bonds, so a bond that breaks in a step adds no force in it
    params_class = BreakParams
    topology = topology
    in_relax = False
    axes = {"break_strain": ("chains.break_strain", "1", "bond strain at which a bond breaks")}
    example = {"chains.break_strain": 10.0}  # set, but never reached in the generic checks
    fields = {"chains": (Declared(
        "break_strain", Optional[float], None,
        """a bond breaks, permanently, when stretched beyond (1 + break_strain) x its rest length.
        Default unset (= false): the paper's bonds never break.  Does not change the prepared
        packing (FIRE never breaks a bond).""",
        check=lambda v, chains: require(v is None or v > 0, "break_strain", v, "must be > 0",
                                        "give the bond strain at which a bond breaks, e.g. 0.2, or leave it unset")),)}
    switch = "chains.break_strain"
    lammps_refusal = ("fix bond/break breaks on distance every N steps, after the forces, which is not "
                      "chainshear's rule", "leave chains.break_strain unset for a LAMMPS cross-check")

    def declared(self, scene):
        return scene.chains.active and scene.chains.break_strain is not None

    def params(self, scene, topology, alarms=True):
        return BreakParams(topology.bi, topology.bj, topology.rest, 1.0 + float(scene.chains.break_strain),
                           topology.alive, topology.excl_prev, topology.excl_next)

    def state(self, params):
        st = {"alive": params.alive}
        if params.excl_prev is not None:
            st["excl_prev"] = params.excl_prev
            st["excl_next"] = params.excl_next
        return st


register(BondBreaking())
