"""The engine benchmark's parts run (speed itself is printed by ``chainshear bench``, never asserted)."""

import numpy as np
import pytest

from chainshear.engine import Chains, Observables, Protocol, Scene, prepare
from chainshear.engine.bench import _term_costs


def test_term_costs_time_every_declared_force_term_of_a_chain_scene():
    scene = Scene(n_particles=256, chains=Chains(length=16, bending=1.0), protocol=Protocol(rate=0.1, strain=0.5),
                  observables=Observables(sigma_xy=None))
    costs = _term_costs(scene, prepare(scene))
    assert set(costs) == {"contacts", "bonds", "bending"} and all(t > 0 for t in costs.values())


def test_thread_scaling_measures_every_figure_in_every_round(capsys):
    """``chainshear bench --threads 1,2``: each round times one and two threads in this process
    and, in fresh processes, one run alone and two side by side (the ceiling, like with like);
    the row has every round's figures and prints the efficiency's range over the rounds."""
    from chainshear.engine.bench import thread_scaling

    rows = thread_scaling(sizes=(1024,), strain=0.02, threads=(1, 2), vs_lammps=False, repeat=2, chains=False)
    (row,) = rows
    assert [len(row["walls"][k]) for k in (1, 2)] == [2, 2] and len(row["alone"]) == len(row["side_by_side"]) == 2
    assert all(t > 0 for t in row["alone"] + row["side_by_side"])
    ceilings = [2 * a / s for a, s in zip(row["alone"], row["side_by_side"])]
    speedups = [a / b for a, b in zip(row["walls"][1], row["walls"][2])]
    assert row["ceiling"] == pytest.approx(np.median(ceilings)) and row["speedup"] == pytest.approx(np.median(speedups))
    assert row["efficiency_rounds"] == pytest.approx([s / c for s, c in zip(speedups, ceilings)])
    assert row["efficiency"] == pytest.approx(np.median(row["efficiency_rounds"]))
    out = capsys.readouterr().out
    lo, hi = (round(100 * f) for f in sorted(row["efficiency_rounds"]))
    assert f"({lo}-{hi} %)" in out and "N = 1024, no chain" in out
