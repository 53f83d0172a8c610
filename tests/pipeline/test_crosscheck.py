"""``chainshear crosscheck`` and ``chainshear bench --vs-lammps`` as a user runs them (needs the
lammps extra, which the test extra installs)."""

import os

from chainshear.engine import Chains, Observables, Protocol, Scene
from chainshear.pipeline.cli import main
from tests import references
from tests.pipeline.conftest import write_study

lammps = references.lammps()  # CI fails without it; a local run without the extra skips this module

STUDY = """
name = "xc"
[scene]
n_particles = 256
[scene.chains]
length = 16
[scene.protocol]
rate = 0.05
strain = 0.15
[scene.observables]
sigma_xy = { every = 0.005 }
[sweep]
seed = [0, 1]
"""


def test_crosscheck_prints_both_curves_the_window_and_times(tmp_path, capsys):
    path = write_study(tmp_path, STUDY, "xc")
    out = str(tmp_path / "store")
    assert main(["crosscheck", path, "--sel", "seed=0", "--out", out]) == 0
    text = capsys.readouterr().out
    assert "agree within 2% of max|sigma|" in text and "chainshear:" in text and "LAMMPS:" in text
    window = float(text.split("up to strain ")[1].split()[0])
    assert window >= 0.05  # the deterministic window of this scene (measured: the whole 0.15)
    figs = os.listdir(os.path.join(out, "figures"))
    assert any(f.startswith("crosscheck-xc-seed0") for f in figs)


def test_crosscheck_over_seeds_compares_the_statistics(tmp_path, capsys):
    path = write_study(tmp_path, STUDY, "xc")
    assert main(["crosscheck", path, "--seeds", "2", "--out", str(tmp_path / "store")]) == 0
    text = capsys.readouterr().out
    assert "over 2 seeds" in text and "peak" in text and "plateau" in text


def test_crosscheck_refuses_what_lammps_cannot_run(tmp_path, capsys):
    text = STUDY.replace("rate = 0.05\nstrain = 0.15", 'kind = "cyclic"\nrate = 0.05')
    path = write_study(tmp_path, text, "xc")
    assert main(["crosscheck", path, "--sel", "seed=0", "--out", str(tmp_path / "store")]) == 2
    err = capsys.readouterr().err
    assert "protocol.kind" in err and "Fix:" in err
    assert not os.path.exists(tmp_path / "store")


def test_crosscheck_needs_every_dimension_selected(tmp_path, capsys):
    path = write_study(tmp_path, STUDY, "xc")
    assert main(["crosscheck", path, "--out", str(tmp_path / "store")]) == 2
    assert "--sel seed=0" in capsys.readouterr().err


def test_bench_vs_lammps_prints_both_engines_side_by_side(capsys):
    from chainshear.engine.bench import whole_runs

    small = Scene(n_particles=256, chains=Chains(count=1, length=16), protocol=Protocol(rate=0.05, strain=0.2),
                  observables=Observables(sigma_xy=None))
    rows = whole_runs(vs_lammps=True, scenes=[("Fig. 1-like, small", small)])
    text = capsys.readouterr().out
    assert "LAMMPS" in text and "ratio" in text
    assert rows[0]["steps"] == 800 and rows[0]["lammps"] > 0 and rows[0]["ratio"] > 0


def test_bench_repeat_alternates_the_engines_and_reports_medians_and_the_ratio_range(capsys):
    import numpy as np

    from chainshear.engine.bench import whole_runs

    small = Scene(n_particles=256, protocol=Protocol(rate=0.05, strain=0.2), observables=Observables(sigma_xy=None))
    row = whole_runs(vs_lammps=True, scenes=[("Fig. 1-like, small", small)], repeat=3)[0]
    text = capsys.readouterr().out
    assert "3 times alternating with LAMMPS" in text and "ratio range" in text
    assert len(row["runs"]) == len(row["lammps_runs"]) == len(row["ratios"]) == 3
    assert row["run"] == np.median(row["runs"]) and row["lammps"] == np.median(row["lammps_runs"])
    assert f"{min(row['ratios']):6.2f}-{max(row['ratios']):.2f}x" in text
