"""An independent reference for the Lees-Edwards minimum image: every pair's separation is the
shortest of all lattice images r_i - r_j + n_a (Lx, 0) + n_b (offset, Ly), found by brute force
(numpy, not the engine's ``displacement``).  The engine's neighbour list, contact and bond forces
and sigma_xy and potential energy must agree with it to round-off at offsets over the whole period -- tiny, near half
the box, half, just past half, near a whole box -- in square and non-square boxes."""

import numpy as np
import pytest

from chainshear.engine import terms
from chainshear.engine.partition import NeighborList
from tests.engine.lists import build_all
from chainshear.engine.terms.bonds import BondParams
from chainshear.engine.terms.contacts import ContactParams
from chainshear.engine.topology import Topology

KG, KB = 300.0, 3000.0
FRACTIONS = [0.0, 1e-12, 1e-3, 0.25, 0.5 - 1e-9, 0.5, 0.5 + 1e-9, 0.75, 1.0 - 1e-3, 1.0 - 1e-12]


def _images(Lx, Ly, offset):
    return np.array([[na * Lx + nb * offset, nb * Ly] for na in range(-3, 4) for nb in range(-2, 3)])


def _shortest(d, imgs):
    cand = d[None, :] + imgs
    k = np.argmin(np.einsum("ij,ij->i", cand, cand))
    return cand[k]


def reference(pos, rad, Lx, Ly, offset, bonds):
    """(forces, W_xy, contact pairs, potential energy) from the all-images minimum image."""
    imgs = _images(Lx, Ly, offset)
    n = pos.shape[0]
    f = np.zeros_like(pos)
    w = 0.0
    e = 0.0
    bonded = {(int(i), int(j)) for i, j in bonds}
    pairs = set()
    for i in range(n):
        for j in range(i + 1, n):
            v = _shortest(pos[i] - pos[j], imgs)
            r = np.hypot(*v)
            fm = 0.0
            if (i, j) in bonded:
                fm += KB * (rad[i] + rad[j] - r) / r
                e += 0.5 * KB * (r - rad[i] - rad[j]) ** 2
            elif r < rad[i] + rad[j]:
                fm += KG * (rad[i] + rad[j] - r) / r
                e += 0.5 * KG * (rad[i] + rad[j] - r) ** 2
                pairs.add((i, j))
            f[i] += fm * v
            f[j] -= fm * v
            w += v[0] * fm * v[1]
    return f, w, pairs, e


def _config(Lx, Ly, offset, seed):
    """60 disks; beads 0..7 a chain laid across the sliding plane (its image above shifted by
    the offset), within 5 % of rest length."""
    rng = np.random.default_rng(seed)
    n = 60
    pos = rng.uniform(0, 1, (n, 2)) * [Lx, Ly]
    rad = np.where(rng.random(n) < 0.5, 1.0, 1.4)
    rad[:8] = 1.0
    p = np.array([0.3 * Lx, Ly - 5.0])
    for k in range(8):
        pos[k] = p
        p = p + 2.0 * rng.uniform(0.95, 1.05) * np.array([np.sin(a := rng.uniform(-0.5, 0.5)), np.cos(a)])
    # fold into the box through the sliding boundary: above the top means x - offset at the bottom
    above = pos[:, 1] >= Ly
    pos[above, 1] -= Ly
    pos[above, 0] -= offset
    pos[:, 0] %= Lx
    return pos, rad


@pytest.mark.parametrize("box", [(24.0, 24.0), (30.0, 18.0), (18.0, 33.0)])
@pytest.mark.parametrize("frac", FRACTIONS)
def test_engine_matches_the_all_images_minimum_image(box, frac):
    Lx, Ly = box
    offset = frac * Lx
    pos, rad = _config(Lx, Ly, offset, seed=int(frac * 1e6) % 1000 + int(Lx))
    topo = Topology.build(rad, np.array([0]), np.array([8]))
    assert (pos[:8, 1] > Ly - 6).any() and (pos[:8, 1] < 6).any(), "the chain does not cross the plane"
    nl = NeighborList(pos.shape[0], Lx, Ly, rad.max(), 0.6, excl_prev=topo.excl_prev, excl_next=topo.excl_next)
    npairs = build_all(nl.t, pos, rad, Lx, Ly, offset)
    listed = {(min(a, b), max(a, b)) for a, b in zip(nl.pi[:npairs].tolist(), nl.pj[:npairs].tolist())}
    f_ref, w_ref, contacts, e_ref = reference(pos, rad, Lx, Ly, offset, zip(topo.bi, topo.bj))
    assert contacts, "no contact in the configuration: the check would be empty"
    assert contacts <= listed and len(listed) == npairs
    params = (ContactParams(KG, 0.0), BondParams(topo.bi, topo.bj, topo.rest, KB, topo.alive))
    fr = terms.Frame(pos, rad, Lx, Ly, offset, nl.pi, nl.pj, nl.pc, npairs)
    f = np.zeros_like(pos)
    terms.compute_forces(params, fr, f)
    scale = np.abs(f_ref).max()
    assert np.abs(f - f_ref).max() <= 1e-12 * scale
    w = terms.virial(params, fr)
    assert w[2] == pytest.approx(w_ref, rel=1e-12, abs=1e-12 * scale)
    assert terms.potential_energy(params, fr) == pytest.approx(e_ref, rel=1e-12)
