"""Preparation: composition, chain placement (straight, helix, zigzag, on or off the sliding plane)."""

import numpy as np
import pytest

from chainshear.engine import Chains, PlacementError, Relax, Scene, SceneError, fields, prepare, scene_from_dict
from chainshear.engine.packing import _closest_nonbonded, chain_beads, composition


def test_composition_keeps_half_small_and_the_box_independent_of_chain_length():
    a = Scene(n_particles=4096)
    b = Scene(n_particles=4096, chains=Chains(count=1, length=128))
    ra, rb = composition(a), composition(b)
    assert (ra == 1.0).sum() == 2048 == (rb == 1.0).sum()
    assert a.box_length == pytest.approx(b.box_length) == pytest.approx(128.0, abs=0.01)


def test_prepare_is_deterministic_and_relaxed(chain_scene):
    p1, p2 = prepare(chain_scene), prepare(chain_scene)
    assert np.array_equal(p1.pos, p2.pos) and np.array_equal(p1.rad, p2.rad)
    assert p1.max_force < chain_scene.relax.ftol
    p3 = prepare(chain_scene.replace(seed=5))
    assert not np.array_equal(p1.pos, p3.pos)


def test_perpendicular_chain_of_length_W_is_straight_and_crosses_the_sliding_plane():
    s = Scene(n_particles=1024, chains=Chains(count=1, length=32))
    pts, helix = chain_beads(s, s.box_length, s.box_length)
    assert not helix
    assert np.allclose(pts[:, 0], pts[0, 0])  # vertical
    y = pts[:, 1]
    assert y.min() < 1.5 and y.max() > s.box_length - 1.5  # centred on y = 0 = Ly


def test_chain_centred_in_box_option():
    s = Scene(n_particles=1024, chains=Chains(count=1, length=16, y_center=0.5))
    pts, _ = chain_beads(s, s.box_length, s.box_length)
    assert pts[:, 1].mean() == pytest.approx(0.5 * s.box_length)
    assert pts[:, 1].min() > 10  # far from the sliding plane


def test_long_chain_becomes_a_helix_with_the_documented_shift():
    s = Scene(n_particles=1024, chains=Chains(count=1, length=64, wrap_spacing=8.0))
    L = s.box_length
    pts, helix = chain_beads(s, L, L)
    assert helix
    d = np.diff(pts, axis=0)
    d -= L * np.round(d / L)
    assert np.allclose(np.hypot(d[:, 0], d[:, 1]), 2.0)
    assert np.allclose(d[:, 0] / d[:, 1], 8.0 / L)  # x shift of wrap_spacing per wrap around y


def test_several_chains_evenly_spaced():
    s = Scene(n_particles=1024, chains=Chains(count=2, length=20))
    pts, _ = chain_beads(s, s.box_length, s.box_length)
    assert pts[0, 0] == pytest.approx(s.box_length / 4) and pts[20, 0] == pytest.approx(3 * s.box_length / 4)


def test_unplaceable_chain_is_refused_before_running():
    with pytest.raises(PlacementError) as err:
        Scene(n_particles=1024, chains=Chains(count=4, length=128, wrap_spacing=8.0))
    assert "chains" in err.value.field
    with pytest.raises(SceneError):
        Scene(n_particles=1024, chains=Chains(count=1, length=1))


def test_orientation_zero_lays_the_chain_along_the_flow():
    s = Scene(n_particles=1024, chains=Chains(count=1, length=20, orientation=0.0))
    pk = prepare(s)
    d = np.diff(pk.pos[:20], axis=0)
    d -= np.array(pk.box) * np.round(d / np.array(pk.box))
    # relaxation among the monomers makes it meander a little (f_perp ~0.15, vs 1 when perpendicular)
    assert np.abs(d[:, 1]).sum() / np.hypot(d[:, 0], d[:, 1]).sum() < 0.25


def test_long_chain_as_a_zigzag_spans_the_box_once_with_slack():
    s = Scene(n_particles=4096, chains=Chains(length=128, placement="zigzag", zigzag_run=8))
    L = s.box_length
    pts, helix = chain_beads(s, L, L)
    assert not helix
    d = np.diff(pts, axis=0)
    d -= L * np.round(d / L)
    assert np.allclose(np.hypot(d[:, 0], d[:, 1]), 2.0)  # bonds at rest length
    ca = -d[:, 1] / 2.0
    assert np.allclose(ca, ca[0]) and ca[0] == pytest.approx((L - 2.1) / (127 * 2.0))
    signs = np.sign(d[:, 0])
    assert np.all(signs[:8] == signs[0]) and np.all(signs[8:16] == -signs[0])  # runs of 8 bonds
    assert -d[:, 1].sum() == pytest.approx(L - 2.1)  # spans the height once (less 1.05 diameters)
    assert _closest_nonbonded(pts, 1, 128, L, L) >= 0.99 * 2.0
    prepare(s.replace(n_particles=4096))  # FIRE reaches a packing around it


def test_zigzag_too_long_or_not_perpendicular_is_refused():
    with pytest.raises(PlacementError) as err:
        scene_from_dict({"n_particles": 4096, "chains": {"length": 140, "placement": "zigzag"}})
    assert err.value.field == "chains.length" and "helix" in str(err.value)
    with pytest.raises(SceneError) as err:
        scene_from_dict({"n_particles": 4096, "chains": {"length": 128, "placement": "zigzag", "orientation": 60}})
    assert err.value.field == "chains.placement"


def test_fire_steps_at_the_monomers_bound_with_the_beads_made_heavier(monkeypatch):
    """FIRE's inertia is free: the beads get the mass that slows their bond vibration to the
    monomers' frequency, so both stages (chain held, then everything free) step at the chain-free
    bound; the held beads do not move in the first stage, and the packing is relaxed all the same."""
    from chainshear.engine import dt_bound, packing

    scene = Scene(n_particles=512, chains=Chains(count=1, length=16, stiffness=10.0))
    seen = []
    real = packing.fire

    def spy(pos, rad, mobile, *args):
        before = pos[~mobile].copy()
        out = real(pos, rad, mobile, *args)
        seen.append((mobile.all(), args[-1], np.array_equal(before, pos[~mobile])))
        return out

    monkeypatch.setattr(packing, "fire", spy)
    pk = prepare(scene)
    chain_free = dt_bound(scene.replace(chains=Chains(count=0)))
    assert [s[0] for s in seen] == [False, True] and seen[0][2]
    for _, settings, _ in seen:
        assert settings.dt_max == pytest.approx(scene.relax.dt_max * chain_free)
        heavier = (chain_free / dt_bound(scene)) ** 2
        assert np.allclose(settings.inv_mass[:16], 1.0 / (scene.mass * heavier))
        assert np.all(settings.inv_mass[16:] == 1.0 / scene.mass)
    assert heavier > 3.5 and pk.max_force < scene.relax.ftol


class _Recorder:
    """A scene that records the dotted path of every field the code it is handed reads."""

    def __init__(self, obj, path, log):
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_path", path)
        object.__setattr__(self, "_log", log)

    def __getattr__(self, name):
        import dataclasses

        v = getattr(self._obj, name)
        path = f"{self._path}.{name}" if self._path else name
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return _Recorder(v, path, self._log)
        if name in fields.names_of(self._obj):  # its own fields and those the force terms declare
            self._log.add(path)
        return v


def _identity_paths(d, prefix=""):
    out = set()
    for k, v in (d or {}).items():
        path = f"{prefix}{k}"
        out |= _identity_paths(v, path + ".") if isinstance(v, dict) else {path}
    return out


@pytest.mark.parametrize("chains", [Chains(count=0), Chains(count=1, length=16, bending=0.2, break_strain=0.3),
                                    Chains(count=1, length=24, placement="zigzag", zigzag_run=4)],
                         ids=["no chain", "bending and breaking", "zigzag"])
def test_every_field_the_preparation_reads_is_part_of_the_packings_identity(chains):
    """The packing's identity (Scene.packing_dict) is derived from the fields' declarations
    (fields.PACKING); here the preparation runs on a scene that records what it reads, and every
    field read must be in that identity -- so a new field that FIRE or the placement reads, left
    undeclared, fails this test instead of silently sharing packings that differ."""
    from chainshear.engine import packing as P

    scene = Scene(n_particles=256, chains=chains)
    log = set()
    P.prepare(_Recorder(scene, "", log))
    identity = _identity_paths(scene.packing_dict())
    assert log, "the recorder saw nothing"
    def at_omitted_default(path):  # an ADDITIVE field at its default is in the identity by its absence
        *parents, name = path.split(".")
        obj = scene
        for part in parents:
            obj = getattr(obj, part)
        return fields.is_omitted(obj, name)

    missing = sorted(p for p in log if p not in identity and not at_omitted_default(p)
                     and not (p.startswith("chains.") and not chains.active))
    assert not missing, f"read by the preparation but not in the packing's identity: {missing}"
    # and what is declared changes the identity: a different value, a different packing
    moved = Scene(n_particles=256, chains=chains, relax=Relax(ftol=scene.relax.ftol / 2))
    assert moved.packing_dict() != scene.packing_dict()
