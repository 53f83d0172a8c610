from chainshear.engine import Chains, Scene, scene_from_dict
from chainshear.pipeline.hashing import digest, normalise


def test_numbers_are_normalised_before_hashing():
    assert digest({"a": 0.1 + 0.2}) == digest({"a": 0.3})
    assert digest({"a": -0.0}) == digest({"a": 0.0})
    assert digest({"b": 1, "a": 2}) == digest({"a": 2, "b": 1})
    assert normalise((1, 2.0)) == [1, 2.0]
    # int-typed and float-typed scene fields are converted by the scene, so 1 and 1.0 agree
    assert Scene.from_dict({"damping": 10}).to_dict() == Scene.from_dict({"damping": 10.0}).to_dict()


def test_default_scene_hash_is_pinned():
    """If this changes, every stored result is orphaned: change it only on purpose."""
    assert digest({"x": 1.5, "y": [1, "a"]}) == "3aa039d3c1b334be"
    assert digest(Scene().to_dict()) == PINNED_SCENE_HASH


PINNED_SCENE_HASH = "39b0ecdc8c65ca49"  # Scene() with numerics.block_rows (result format 5)


def test_additive_fields_at_their_default_leave_hashes_unchanged():
    """chains.placement and chains.zigzag_run came after the pinned hash: at their defaults they
    are not in the dict, so stored results stay valid; set, they are, and round-trip."""
    assert "placement" not in Scene().to_dict()["chains"]
    z = Scene(n_particles=4096, chains=Chains(length=128, placement="zigzag"))
    d = z.to_dict()
    assert d["chains"]["placement"] == "zigzag" and scene_from_dict(d) == z
    assert digest(d) != digest(z.replace(chains=Chains(length=128)).to_dict())


def test_a_new_preparation_gives_new_packings_and_new_task_hashes(tmp_path, monkeypatch):
    """A task's hash includes its packing's identity, which names the preparation version: the
    same scene prepared by a changed algorithm is a new task, so a store never serves a run made
    on the old sample for the new one."""
    import dataclasses

    from chainshear.engine import kinds
    from chainshear.pipeline import load_study
    from tests.pipeline.conftest import write_study

    text = "[scene]\nn_particles = 128\n[sweep]\nchain_length = [0, 8]\n"
    old = load_study(write_study(tmp_path, text, "a"))
    kind = kinds.get("sheared_packing")  # the kind names its preparation's version
    monkeypatch.setitem(kinds.KINDS, kind.name, dataclasses.replace(kind, preparation=kind.preparation + 1))
    new = load_study(write_study(tmp_path, text, "b"))
    assert [t.scene for t in old.tasks] == [t.scene for t in new.tasks]
    assert all(a.packing_hash != b.packing_hash and a.hash != b.hash for a, b in zip(old.tasks, new.tasks))


def test_distinct_values_keep_distinct_hashes():
    """Normalising must not merge what differs (mutation testing found negatives hashed as 0):
    signs, small differences beyond 12 digits' rounding, infinities, types that mean different
    scenes (a string "1" is not the number 1)."""
    values = [-1.5, -1e-9, 0.0, 1e-9, 1.5, 2.0, 1.000000001, float("inf"), float("-inf"), "1", 1, None, True, [1.5]]
    hashes = [digest({"a": v}) for v in values]
    assert len(set(hashes)) == len(values)
    assert normalise(-1.5) == -1.5 and normalise(-1e-300) == -1e-300


def test_numpy_scalars_hash_as_their_python_values_and_other_objects_are_refused():
    import numpy as np
    import pytest

    assert normalise(np.float64(0.1) + np.float64(0.2)) == 0.3
    assert normalise(np.int64(3)) == 3 and isinstance(normalise(np.int64(3)), int)
    assert digest({"a": np.float32(2.0)}) == digest({"a": 2.0})
    with pytest.raises(TypeError, match="cannot hash a object"):
        normalise(object())
