"""The engine benchmark's parts run (speed itself is printed by ``chainshear bench``, never asserted)."""

from chainshear.engine import Chains, Observables, Protocol, Scene, prepare
from chainshear.engine.bench import _term_costs


def test_term_costs_time_every_declared_force_term_of_a_chain_scene():
    scene = Scene(n_particles=256, chains=Chains(length=16, bending=1.0), protocol=Protocol(rate=0.1, strain=0.5),
                  observables=Observables(sigma_xy=None))
    costs = _term_costs(scene, prepare(scene))
    assert set(costs) == {"contacts", "bonds", "bending"} and all(t > 0 for t in costs.values())
