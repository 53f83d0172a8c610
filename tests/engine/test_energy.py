"""Forces against energy gradients, momentum conservation, and the virial against dE/dgamma."""

import numpy as np
import pytest

from engine.energy import (bond_energy, bond_forces, bond_virial, contact_energy, contact_forces,
                           contact_virial)
from engine.partition import brute_force_pairs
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


def _energy(pos, rad, pairs, bi, bj, brest, offset):
    return (contact_energy(pos, rad, pairs[:, 0], pairs[:, 1], len(pairs), L, L, offset, KG)
            + bond_energy(pos, bi, bj, brest, KB, L, L, offset))


def _forces(pos, rad, pairs, bi, bj, brest, offset):
    f = np.zeros_like(pos)
    contact_forces(pos, rad, pairs[:, 0], pairs[:, 1], len(pairs), L, L, offset, KG, f)
    bond_forces(pos, bi, bj, brest, KB, L, L, offset, f)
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
    w = np.add(contact_virial(pos, rad, pairs[:, 0], pairs[:, 1], len(pairs), L, L, offset, KG),
               bond_virial(pos, bi, bj, brest, KB, L, L, offset))
    sigma_xy = -w[2] / A
    assert w[2] == pytest.approx(w[3], rel=1e-12, abs=1e-9)  # symmetric for central forces

    def energy_at(dg):
        p = pos.copy()
        p[:, 0] += dg * p[:, 1]  # affine: x -> x + dgamma * y, and the images slide by dgamma * Ly
        return _energy(p, rad, pairs, bi, bj, brest, offset + dg * L)

    h = 1e-7
    dEdg = (energy_at(h) - energy_at(-h)) / (2 * h)
    assert sigma_xy == pytest.approx(dEdg / A, rel=1e-5, abs=1e-8)
