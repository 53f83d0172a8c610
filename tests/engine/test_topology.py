"""The bonded structure, checked against an enumeration written here from its definition (the
LAMMPS bending check writes the engine's own angle list into its data file, so the list needs a
reference of its own): every pair of bonds that share a bead makes one angle, centred on the
shared bead; no angle spans two chains; the bond columns name the angle's own bonds."""

import itertools

import numpy as np
import pytest

from chainshear.engine.topology import Topology


def _reference_angles(bi, bj):
    """Angles from the bond list alone: for every two bonds with a common bead b, the triplet
    (other end of the first, b, other end of the second) with the two bond indices, ordered along
    the chain (the end with the lower index first)."""
    out = set()
    for p, q in itertools.combinations(range(len(bi)), 2):
        shared = {bi[p], bj[p]} & {bi[q], bj[q]}
        if len(shared) != 1:
            continue
        (b,) = shared
        a = bi[p] + bj[p] - b
        c = bi[q] + bj[q] - b
        (a, ab), (c, bc) = sorted([(a, p), (c, q)])
        out.add((int(a), int(b), int(c), int(ab), int(bc)))
    return out


@pytest.mark.parametrize("starts, lens", [([0], [12]), ([3, 20, 40], [10, 2, 7]), ([5], [3]), ([0, 8], [8, 8])])
def test_angles_are_every_pair_of_bonds_sharing_a_bead(starts, lens):
    n = 60
    rad = np.where(np.arange(n) % 2 == 0, 1.0, 1.4)
    t = Topology.build(rad, np.array(starts), np.array(lens))
    # bonds: consecutive beads within each chain, none across chains
    want_bonds = {(s + k, s + k + 1) for s, L in zip(starts, lens) for k in range(L - 1)}
    assert set(zip(t.bi.tolist(), t.bj.tolist())) == want_bonds
    assert np.allclose(t.rest, rad[t.bi] + rad[t.bj])
    got = {tuple(int(x) for x in row) for row in t.angles}
    assert len(got) == len(t.angles)  # no angle twice
    assert got == _reference_angles(t.bi.tolist(), t.bj.tolist())
    assert len(got) == sum(max(L - 2, 0) for L in lens)
    # the exclusions are exactly the bonded partners
    for i in range(n):
        partners = {j for a, b in want_bonds for j in (a, b) if i in (a, b) and j != i}
        listed = {int(x) for x in (t.excl_prev[i], t.excl_next[i]) if x >= 0}
        assert listed == partners


def test_no_chain_no_bonds_no_angles_and_bonded_contacts_exclude_nothing():
    rad = np.ones(10)
    t = Topology.build(rad, np.zeros(0, int), np.zeros(0, int))
    assert t.n_bonds == 0 and len(t.angles) == 0 and t.excl_prev is None
    t = Topology.build(rad, np.array([0]), np.array([5]), exclude_bonded=False)
    assert t.n_bonds == 4 and t.excl_prev is None
