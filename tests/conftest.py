import os

# numba sizes its thread pool once, at import, from NUMBA_NUM_THREADS (default: the cores): the
# thread tests compare 1, 2 and 3 threads bit for bit, also on CI's 2 cores
os.environ.setdefault("NUMBA_NUM_THREADS", "4")

import numpy as np
import pytest

from chainshear.engine import Chains, Protocol, Scene, prepare


@pytest.fixture(scope="session")
def small_scene():
    """N = 256 chain-free scene, quick to prepare and run."""
    return Scene(n_particles=256, protocol=Protocol(rate=0.05, strain=0.5))


@pytest.fixture(scope="session")
def chain_scene():
    """N = 1024 with one perpendicular chain of L = W = 32 beads across the sliding plane."""
    return Scene(n_particles=1024, chains=Chains(count=1, length=32), protocol=Protocol(rate=0.05, strain=0.5))


@pytest.fixture(scope="session")
def chain_packing(chain_scene):
    return prepare(chain_scene)


def random_config(n, L, seed, r=(1.0, 1.4)):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, L, size=(n, 2))
    rad = np.where(rng.random(n) < 0.5, r[0], r[1])
    return pos, rad
