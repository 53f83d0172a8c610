"""Scenes round-trip through dicts and refuse bad input with the field, the value and the fix."""

import pytest

from chainshear.engine import Chains, Numerics, Protocol, PulledChainScene, Scene, SceneError, scene_from_dict


def test_round_trip_through_builtins():
    s = Scene(n_particles=512, chains=Chains(count=1, length=10), protocol=Protocol(kind="cyclic", amplitude=0.3))
    d = s.to_dict()
    assert scene_from_dict(d) == s
    import json

    assert scene_from_dict(json.loads(json.dumps(d))) == s
    p = PulledChainScene(length=10)
    assert scene_from_dict(p.to_dict()) == p


@pytest.mark.parametrize("data, field, hint", [
    ({"protocl": {}}, "protocl", "protocol"),
    ({"chains": {"lenght": 3}}, "chains.lenght", "length"),
    ({"protocol": {"rate": -0.1}}, "protocol.rate", "positive"),
    ({"protocol": {"rate": "fast"}}, "protocol.rate", "number"),
    ({"protocol": {"ramp": -0.1}}, "protocol.ramp", ">= 0"),
    ({"protocol": {"kind": "cyclic", "ramp": 0.1}}, "protocol.ramp", "steady run only"),
    ({"protocol": {"strain": 0.5, "ramp": 0.5}}, "protocol.ramp", "before the full rate"),
    ({"n_particles": 4096, "protocol": {"rate": 0.5}}, "protocol.ramp", "pass through each other"),
    ({"n_particles": 4096, "protocol": {"kind": "cyclic", "rate": 0.5}}, "protocol.rate", "a cyclic run has no ramp"),
    ({"n_particles": 10.5}, "n_particles", "whole number"),
    ({"numerics": {"dt": 0.1}}, "numerics.dt", "stability"),
    ({"drive": "sideways"}, "drive", "boundary"),
    ({"observables": {"sigma_xy": {"every": 0}}}, "observables.sigma_xy.every", "nothing would be recorded"),
    ({"kind": "pulled_chain", "stiffness": 400.0}, "dt", "stability"),
])
def test_bad_input_names_field_value_and_fix(data, field, hint):
    with pytest.raises(SceneError) as err:
        scene_from_dict(data)
    assert err.value.field == field
    assert hint in str(err.value)
    assert "Fix:" in str(err.value)


def test_a_ramp_of_zero_leaves_the_scene_dict_and_so_every_stored_hash_as_before():
    assert "ramp" not in Scene().to_dict()["protocol"]
    ramped = Scene(protocol=Protocol(ramp=0.05))
    assert ramped.to_dict()["protocol"]["ramp"] == 0.05 and scene_from_dict(ramped.to_dict()) == ramped


def test_a_fast_start_is_refused_only_without_a_ramp_and_below_its_limit():
    """The start-up check: the boundary's start speed against what a contact can stop."""
    from chainshear.engine.stability import start_stop

    with pytest.raises(SceneError) as err:
        Scene(n_particles=4096, protocol=Protocol(rate=0.5))
    assert err.value.field == "protocol.ramp" and "2.6" in str(err.value)
    ramped = Scene(n_particles=4096, protocol=Protocol(rate=0.5, ramp=0.05))  # ramped: accepted
    assert start_stop(ramped) > 2.0 > start_stop(Scene(n_particles=4096))   # the paper's rate starts from rest
    Scene(n_particles=4096, protocol=Protocol(rate=0.5), numerics=Numerics(max_start_stop=3.0))
    assert "max_start_stop" not in Scene().to_dict()["numerics"]          # no stored hash changes


def test_observable_can_be_switched_off_with_false():
    s = scene_from_dict({"observables": {"sigma_xy": False, "energy": {"every": 0.1}}})
    assert s.observables.sigma_xy is None and s.observables.energy.every == 0.1


def test_packing_dict_ignores_run_parameters():
    a = Scene(chains=Chains(count=1, length=16))
    b = a.replace(protocol=Protocol(rate=1e-3), damping=5.0)
    assert a.packing_dict() == b.packing_dict()
    assert a.packing_dict() != a.replace(seed=3).packing_dict()
    assert a.packing_dict() == a.replace(numerics=Numerics(dt=0.01, max_speed=30.0)).packing_dict()


@pytest.mark.parametrize("change", [dict(contact_stiffness=600.0), dict(mass=2.0),
                                    dict(numerics=Numerics(skin=0.8)), dict(numerics=Numerics(plane_rows=3)),
                                    dict(numerics=Numerics(z_contact=5))])
def test_packing_dict_names_every_field_fire_reads(change):
    """FIRE's step comes from the stability bound (stiffnesses, mass, z_contact) and its sums from
    the neighbour list (skin, plane rows): scenes differing in them must not share a sample, or
    which one a store holds would depend on which run prepared it first."""
    a = Scene(chains=Chains(count=1, length=16))
    assert a.packing_dict() != a.replace(**change).packing_dict()


def test_python_callers_may_pass_plain_dicts_for_tables():
    s = Scene(n_particles=512, chains={"length": 10}, observables={"sigma_xy": {"every": 0.05}})
    assert s == Scene(n_particles=512, chains=Chains(length=10),
                      observables=scene_from_dict({"observables": {"sigma_xy": {"every": 0.05}}}).observables)
    p = PulledChainScene(observables={"force": {"every": 5.0}, "f_perp": None})
    assert p.observables.force.every == 5.0 and p.observables.f_perp is None
    with pytest.raises(SceneError) as err:
        Scene(chains={"lenght": 3})
    assert err.value.field == "chains.lenght" and "length" in str(err.value)
    with pytest.raises(SceneError) as err:
        Scene(chains=3)
    assert err.value.field == "chains"
