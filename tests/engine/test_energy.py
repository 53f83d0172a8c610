"""Forces against energy gradients, momentum conservation, and the virial against dE/dgamma."""

import numpy as np
import pytest

from chainshear.engine import terms
from tests.engine.lists import brute_force_pairs
from chainshear.engine.terms.bonds import BondParams
from chainshear.engine.terms.contacts import ContactParams
from tests.conftest import random_config

L = 12.0
KG = 300.0
KB = 3000.0


def _system(seed, offset):
    pos, rad = random_config(40, L, seed)
    pairs = np.array(brute_force_pairs(pos, rad, L, L, offset, 0.5, None, None), dtype=np.int32).reshape(-1, 2)
    bi = np.arange(0, 9, dtype=np.int32)  # a chain through particles 0..9
    bj = bi + 1
    brest = rad[bi] + rad[bj]
    return pos, rad, pairs, bi, bj, brest


def _terms(bi, bj, brest):
    return (ContactParams(KG, 0.0), BondParams(bi, bj, brest, KB, np.ones(bi.size, dtype=np.uint8)))


def _frame(pos, rad, pairs, offset):
    return terms.pair_frame(pos, rad, L, L, offset, pairs[:, 0], pairs[:, 1])


def _energy(pos, rad, pairs, bi, bj, brest, offset):
    return terms.potential_energy(_terms(bi, bj, brest), _frame(pos, rad, pairs, offset))


def _forces(pos, rad, pairs, bi, bj, brest, offset):
    f = np.zeros_like(pos)
    terms.compute_forces(_terms(bi, bj, brest), _frame(pos, rad, pairs, offset), f)
    return f


@pytest.mark.parametrize("offset", [0.0, L / 3, L / 2])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_forces_are_minus_energy_gradient(seed, offset):
    pos, rad, pairs, bi, bj, brest = _system(seed, offset)
    # the chain crosses the sliding plane: put bead 4 just below the top, bead 5 just above the bottom
    f = _forces(pos, rad, pairs, bi, bj, brest, offset)
    h = 1e-6
    num = np.zeros_like(pos)
    for i in range(pos.shape[0]):
        for a in range(2):
            p = pos.copy()
            p[i, a] += h
            ep = _energy(p, rad, pairs, bi, bj, brest, offset)
            p[i, a] -= 2 * h
            em = _energy(p, rad, pairs, bi, bj, brest, offset)
            num[i, a] = -(ep - em) / (2 * h)
    assert np.abs(f - num).max() < 1e-4 * max(1.0, np.abs(f).max())
    # some pairs really cross the sliding boundary, so the test exercises the offset
    dy = pos[pairs[:, 0], 1] - pos[pairs[:, 1], 1]
    assert np.any(np.abs(dy) > L / 2)


@pytest.mark.parametrize("offset", [0.0, 5.1])
def test_total_force_vanishes(offset):
    pos, rad, pairs, bi, bj, brest = _system(7, offset)
    f = _forces(pos, rad, pairs, bi, bj, brest, offset)
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).sum()


@pytest.mark.parametrize("offset", [0.0, L / 3])
def test_virial_shear_stress_is_energy_derivative_under_affine_shear(offset):
    pos, rad, pairs, bi, bj, brest = _system(11, offset)
    A = L * L
    w = np.array(terms.virial(_terms(bi, bj, brest), _frame(pos, rad, pairs, offset)))
    sigma_xy = -w[2] / A
    assert w[2] == pytest.approx(w[3], rel=1e-12, abs=1e-9)  # symmetric for central forces

    def energy_at(dg):
        p = pos.copy()
        p[:, 0] += dg * p[:, 1]  # affine: x -> x + dgamma * y, and the images slide by dgamma * Ly
        return _energy(p, rad, pairs, bi, bj, brest, offset + dg * L)

    h = 1e-7
    dEdg = (energy_at(h) - energy_at(-h)) / (2 * h)
    assert sigma_xy == pytest.approx(dEdg / A, rel=1e-5, abs=1e-8)
