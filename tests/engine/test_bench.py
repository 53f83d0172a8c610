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
    from chainshear.engine.bench import cores_alike, thread_scaling

    rows = thread_scaling(sizes=(1024,), strain=0.02, threads=(1, 2), vs_lammps=False, repeat=2, chains=False)
    (row,) = rows
    assert [len(row["walls"][k]) for k in (1, 2)] == [2, 2] and len(row["alone"]) == len(row["side_by_side"]) == 2
    assert all(t > 0 for t in row["alone"] + row["side_by_side"])
    ceilings = [2 * a / s for a, s in zip(row["alone"], row["side_by_side"])]
    speedups = [a / b for a, b in zip(row["walls"][1], row["walls"][2])]
    assert row["ceiling"] == pytest.approx(np.median(ceilings)) and row["speedup"] == pytest.approx(np.median(speedups))
    assert row["efficiency_rounds"] == pytest.approx([s / c for s, c in zip(speedups, ceilings)])
    assert row["efficiency"] == pytest.approx(np.median(row["efficiency_rounds"]))
    # both side-by-side runs of every round are kept, and the rounds on alike cores are marked by them
    assert [len(d) for d in row["side_by_side_each"]] == [2, 2]
    assert row["side_by_side"] == [max(d) for d in row["side_by_side_each"]]
    assert row["alike_rounds"] == [cores_alike(a, d) for a, d in zip(row["alone"], row["side_by_side_each"])]
    alike = [e for e, ok in zip(row["efficiency_rounds"], row["alike_rounds"]) if ok]
    assert row["efficiency_alike"] == (pytest.approx(np.median(alike)) if alike else None)
    out = capsys.readouterr().out
    lo, hi = (round(100 * f) for f in sorted(row["efficiency_rounds"]))
    assert f"({lo}-{hi} %)" in out and "N = 1024, no chain" in out and f"alike {len(alike)}/2" in out


def test_a_round_counts_as_on_alike_cores_only_if_its_side_by_side_runs_agree_and_the_lone_one_is_not_slower():
    """The bench's filter for rounds whose ceiling a shared VM did not distort (engine.bench.cores_alike)."""
    from chainshear.engine.bench import ALIKE, cores_alike

    assert cores_alike(1.0, [1.1, 1.12])  # two processes sharing the machine, each a little slower
    assert cores_alike(1.0, [1.0, 1.0 + 0.99 * ALIKE])
    assert not cores_alike(1.0, [1.0, 1.0 + 1.01 * ALIKE])  # one core slowed while the pair ran
    assert not cores_alike(1.3, [1.1, 1.12])  # the lone run slower than both: a ceiling above 2
    assert cores_alike(1.12 * (1.0 + 0.99 * ALIKE), [1.1, 1.12])
    assert not cores_alike(1.0, [1.0, 1.2], tol=0.1) and cores_alike(1.0, [1.0, 1.2], tol=0.25)


def _rows(scene, n, efficiency, alike, vs=None):
    row = {"scene": scene, "n": n, "efficiency_rounds": efficiency, "alike_rounds": alike,
           "walls": {"1": [1.0] * len(efficiency), "2": [0.6] * len(efficiency)}}  # as JSON gives them back
    if vs is not None:
        row["vs_lammps_rounds"] = vs
    return row


def test_pool_takes_its_medians_over_the_rounds_of_every_invocation_not_over_their_medians():
    """``chainshear bench --pool``: each round keeps its efficiency, its alike mark and its LAMMPS
    ratio, so the median over the alike rounds of several invocations is over rounds; an
    invocation whose LAMMPS failed adds rounds without a ratio."""
    from chainshear.engine.bench import pool

    first = [_rows("N = 4096, no chain", 4096, [0.6, 0.9, 0.8], [False, True, True], vs=[1.8, 2.2, 2.1])]
    second = [_rows("N = 4096, no chain", 4096, [0.95], [True]),
              _rows("N = 65536, L = W = 256", 65536, [0.7, 1.0], [False, False])]
    free, chain = pool([first, second])
    assert (free["scene"], free["invocations"], free["rounds"], free["alike"]) == ("N = 4096, no chain", 2, 4, 3)
    assert free["efficiency"] == pytest.approx(0.85)  # the median of invocation medians would be 0.875
    assert free["efficiency_alike"] == pytest.approx(0.9) and free["efficiency_range"] == (0.6, 0.95)
    assert free["vs_lammps"] == pytest.approx(2.1) and free["vs_lammps_alike"] == pytest.approx(2.15)
    assert free["vs_lammps_range"] == (1.8, 2.2)
    assert (chain["n"], chain["rounds"], chain["alike"], chain["efficiency_alike"], chain["vs_lammps"]) == (
        65536, 2, 0, None, None)


def test_the_pooled_table_says_whether_each_median_over_alike_rounds_meets_its_target(capsys):
    from chainshear.engine.bench import efficiency_target, pool, print_pool

    assert efficiency_target(4096) == 0.75 and efficiency_target(65536) == 0.90 and efficiency_target(262144) == 0.90
    print_pool(pool([[_rows("N = 4096, no chain", 4096, [0.8, 0.76], [True, True], vs=[2.5, 1.9]),
                      _rows("N = 65536, no chain", 65536, [0.8, 0.95], [True, False], vs=[2.5, 2.5])]]))
    free, big = capsys.readouterr().out.splitlines()[1:]
    assert "2/2: 78 % met" in free and "2.20x met" in free  # 78 % meets 75 %; LAMMPS 2.2x meets 2x
    assert "1/2: 80 % not met" in big and "90%" in big


def test_thread_scaling_refuses_to_run_no_scene():
    from chainshear.engine.bench import thread_scaling

    with pytest.raises(ValueError, match="no scene"):
        thread_scaling(sizes=(1024,), chains=False, chain_free=False, vs_lammps=False)


def test_the_engine_digest_follows_every_source_file_of_the_engine(tmp_path):
    """``engine_digest`` (what a fresh process importing the engine would run) changes with any
    ``.py`` file of the package and with nothing else."""
    import os
    import shutil

    from chainshear.engine import bench

    here = os.path.dirname(os.path.abspath(bench.__file__))
    copy = tmp_path / "engine"
    shutil.copytree(here, copy, ignore=shutil.ignore_patterns("__pycache__"))
    given = bench.engine_digest(str(copy))
    assert given == bench.engine_digest(str(copy)) == bench.engine_digest()
    (copy / "notes.txt").write_text("not source")
    assert bench.engine_digest(str(copy)) == given
    with open(copy / "terms" / "contacts.py", "a") as fh:
        fh.write("\n")
    assert bench.engine_digest(str(copy)) != given


def test_a_side_by_side_process_that_imported_another_engine_stops_the_bench():
    """The ceiling's processes import the engine afresh: one whose source is not the bench's
    (the tree edited during a bench) raises, naming the fix, instead of timing another engine."""
    from chainshear.engine.bench import _processes

    scene = Scene(n_particles=256, protocol=Protocol(rate=0.1, strain=0.01), observables=Observables(sigma_xy=None))
    pk = prepare(scene)
    with _processes(scene, pk, digest="0" * 16) as times:
        with pytest.raises(RuntimeError, match="source changed during the bench.*Fix:"):
            times(1)
    with _processes(scene, pk) as times:
        assert times(1)[0] > 0
