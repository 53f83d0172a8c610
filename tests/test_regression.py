"""Nothing changes numerically: every recorded array of a set of small scenes, bit for bit.

See ``tests/regression.py`` for the scenes and for how to regenerate the reference knowingly.
"""

import json

import numpy as np
import pytest

from . import regression


@pytest.fixture(scope="module")
def fresh():
    return regression.compute()


@pytest.fixture(scope="module")
def stored():
    with np.load(regression.ARRAYS) as z:
        arrays = {k: z[k] for k in z.files}
    with open(regression.HASHES) as f:
        hashes = json.load(f)
    return arrays, hashes


def test_every_recorded_array_is_bitwise_unchanged(fresh, stored):
    new, _ = fresh
    old, _ = stored
    assert sorted(new) == sorted(old), "the set of recorded arrays changed"
    for key in old:
        a, b = old[key], new[key]
        assert a.shape == b.shape, key
        assert a.dtype == b.dtype or a.dtype.kind == b.dtype.kind == "f", key
        # bitwise: compare the bytes of float64 arrays, so -0.0 vs 0.0 and NaN payloads count too
        assert np.array_equal(np.ascontiguousarray(a, dtype=a.dtype).view(np.uint8),
                              np.ascontiguousarray(b, dtype=a.dtype).view(np.uint8)), key


def test_demo_task_hashes_are_unchanged(fresh, stored):
    assert fresh[1] == stored[1]


def test_the_guard_covers_every_scene_kind_force_term_and_observable(stored):
    """Every variable of every declared observable of both scene kinds is in the reference, and
    every registered force term is declared by one of its scenes (read from the registries, so a
    new observable or term must join the guard)."""
    from chainshear.engine import kinds, scene_from_dict, terms

    arrays, _ = stored
    keys = set(arrays)
    for kind in ("sheared_packing", "pulled_chain"):
        names = [n for n, d in regression.SCENES.items() if d.get("kind", "sheared_packing") == kind]
        for obs in kinds.get(kind).catalogue:
            for var in obs.variables:
                assert any(f"{n}/{var.name}" in keys for n in names), (kind, var.name)
    declared = set().union(*(scene_from_dict(d).features() for d in regression.SCENES.values()
                             if d.get("kind", "sheared_packing") == "sheared_packing"))
    assert declared == set(terms.REGISTRY)
    # the guard is not vacuous: the stress moved, the cyclic run went both ways, bonds broke
    assert np.ptp(arrays["one_chain/sigma_xy"]) > 0
    assert arrays["cyclic/sigma_xy/strain"].min() < 0 < arrays["cyclic/sigma_xy/strain"].max()
    assert arrays["bending_breaking/broken_bonds"].max() >= 1
