"""Accuracy on demand (pipeline/adaptive.py): seeds added in rounds only where a target is missed,
malformed targets refused before anything runs, resumable bit for bit after a SIGKILL."""

import math
import os
import re
import signal

import numpy as np
import pytest
import xarray as xr

from chainshear.pipeline import StudyError, load_study, run_study
from chainshear.pipeline import analysis as an
from chainshear.pipeline.adaptive import dataset_variables, describe, next_count, partial_dataset, replay
from chainshear.pipeline.cli import main
from tests.pipeline.conftest import ACCURACY_STUDY as BASE
from tests.pipeline.conftest import cli, write_study
from tests.pipeline.test_runner import _same, _start, _values, _wait_for


def _study(tmp_path, strain=0.5, lo=3, hi=8, rel=0.05, extra="", name="acc"):
    return write_study(tmp_path, BASE.format(strain=strain, lo=lo, hi=hi, rel=rel) + extra, name)


# --- the round rule -----------------------------------------------------------------------

def test_next_count_asks_for_what_the_error_says_but_at_most_double():
    assert next_count(3, 2.0, 30) == 6            # wants 12, capped at 2n
    assert next_count(4, 1.1, 30) == 5            # wants ceil(4 x 1.21) = 5
    assert next_count(4, 1.01, 30) == 5           # at least one more
    assert next_count(10, 3.0, 12) == 12          # never beyond max_seeds
    assert next_count(3, math.inf, 30) == 6       # an unknown error: double
    assert next_count(4, 0.5, 30) == 5            # asked for fewer (a claim's factor below 1): one more


def test_replay_adds_seeds_only_where_the_target_is_missed(tmp_path):
    st = load_study(_study(tmp_path, lo=3, hi=8, rel=0.02))
    pts = {}
    for t in st.tasks:
        pts.setdefault(t.coords["chain_stiffness"], []).append(t)
    tight = [10.0, 10.01, 9.99, 10.0, 10.0, 10.0, 10.0, 10.0]  # relative error ~0.06 %
    loose = [10.0, 11.0, 9.0, 10.5, 9.5, 10.2, 9.8, 10.1]      # ~5.8 % at 3 seeds
    results = {}
    for k, values in ((5.0, tight), (10.0, loose)):
        for t, v in zip(pts[k][:3], values):
            ds = xr.Dataset({"sigma_xy": ("strain", [0.5 * v, v, 0.5 * v])}, coords={"strain": [0.0, 0.2, 0.4]})
            results[t.hash] = ds
    points, todo = replay(st, results)
    by = {p.coords["chain_stiffness"]: p for p in points}
    assert by[5.0].state == "met" and by[5.0].planned == 3
    assert by[10.0].state == "running" and by[10.0].planned == 6  # (5.8 / 2)^2 x 3 = 25 -> capped at 6
    assert [t.coords["seed"] for t in todo] == [3, 4, 5] and all(t.coords["chain_stiffness"] == 10.0 for t in todo)
    assert by[10.0].error["sigma_xy_peak"] == pytest.approx(np.std(loose[:3], ddof=1) / math.sqrt(3))
    # the same results, offered with seeds the rounds never asked for, change nothing
    extra = {t.hash: results[pts[5.0][0].hash] for t in pts[5.0][3:]}
    points2, todo2 = replay(st, {**results, **extra})
    assert [t.hash for t in todo2] == [t.hash for t in todo]
    assert [p.planned for p in points2] == [p.planned for p in points]
    # a failed seed stops its point (and says so)
    points3, todo3 = replay(st, results, failed={pts[10.0][1].hash})
    assert {p.coords["chain_stiffness"]: p.state for p in points3}[10.0] == "failed" and not todo3


def _by_stiffness(st):
    pts = {}
    for t in st.tasks:
        pts.setdefault(t.coords["chain_stiffness"], []).append(t)
    return pts


def _peak_ds(v, strain=(0.0, 0.2, 0.4)):
    return xr.Dataset({"sigma_xy": ("strain", [0.5 * v, v, 0.5 * v])}, coords={"strain": list(strain)})


def test_an_error_between_one_and_two_targets_is_still_missed(tmp_path):
    """A relative error of 3 % against a 2 % target (ratio 1.5) is a miss: the point gets
    ceil(3 x 1.5^2) = 7 -> at most 2 x 3 = 6 seeds (a ratio rounded down to 1 would call it met)."""
    st = load_study(_study(tmp_path, lo=3, hi=8, rel=0.02))
    sd = 0.3 * math.sqrt(3)  # the standard error of the three values is 0.3, 3 % of their mean 10
    results = {t.hash: _peak_ds(v) for pool in _by_stiffness(st).values() for t, v in zip(pool, (10 - sd, 10.0, 10 + sd))}
    points, todo = replay(st, results)
    assert all(p.state == "running" and p.planned == 6 for p in points) and len(todo) == 6
    assert points[0].error["sigma_xy_peak"] / points[0].mean["sigma_xy_peak"] == pytest.approx(0.03)


def test_the_partial_dataset_holds_the_done_seeds_and_marks_the_rest(tmp_path):
    st = load_study(_study(tmp_path, lo=3, hi=8, rel=0.02))
    pts = _by_stiffness(st)
    results = {t.hash: _peak_ds(10.0 + k) for pool in pts.values() for k, t in enumerate(pool[:3])}
    failed = {pts[10.0][2].hash}
    points, _ = replay(st, results, failed=failed)
    ds = partial_dataset(st, points, {h: r for h, r in results.items() if h not in failed}, failed)
    status = ds.task_status.sel(chain_stiffness=5.0).values
    assert list(status[:3]) == [1, 1, 1] and ds.task_status.sel(chain_stiffness=10.0, seed=2) == -1
    assert np.allclose(ds.sigma_xy.sel(chain_stiffness=5.0, seed=1).values, [5.5, 11.0, 5.5])
    assert np.isnan(ds.sigma_xy.sel(chain_stiffness=10.0, seed=2).values).all()  # failed: no values
    flags = ds.task_status.attrs["flag_values"]
    assert set(np.unique(ds.task_status.values)) <= set(flags.tolist())


def test_what_run_and_status_print_for_each_point(tmp_path):
    st = load_study(_study(tmp_path, lo=3, hi=8, rel=0.02))
    pts = _by_stiffness(st)
    tight = [10.0, 10.01, 9.99]
    loose = [10.0, 11.0, 9.0, 10.5, 9.5, 10.2]
    results = {t.hash: _peak_ds(v) for t, v in zip(pts[5.0], tight)}
    results.update({t.hash: _peak_ds(v) for t, v in zip(pts[10.0], loose)})
    points, todo = replay(st, results)  # 10.0: 3 seeds, then 6 done, still missed: a third round
    lines = describe(points, st.accuracy.targets)
    by = dict(zip((p.coords["chain_stiffness"] for p in points), lines))
    assert by[5.0].startswith("  chain_stiffness=5.0: target met; 3 of 3 seed(s) done after 1 round(s); ")
    rel = np.std(tight, ddof=1) / math.sqrt(3) / np.mean(tight)
    assert f"({rel:.1%})" in by[5.0] and "[relative error <= 0.02]" in by[5.0]
    p10 = [p for p in points if p.coords["chain_stiffness"] == 10.0][0]
    assert p10.rounds == 2 and f"6 of {p10.planned} seed(s) done after 3 round(s)" in by[10.0]


def test_a_sweep_axis_named_after_seed_is_kept_in_the_points(tmp_path):
    """The seed dimension is the only one taken out of a point's coordinates (an axis whose name
    sorts after 'seed', such as skin, is a coordinate like any other)."""
    text = BASE.format(strain=0.5, lo=2, hi=4, rel=0.5).replace("chain_stiffness = [5.0, 10.0]", "skin = [0.8, 1.0]")
    st = load_study(write_study(tmp_path, text, "skin"))
    results = {t.hash: _peak_ds(10.0 + 0.01 * t.coords["seed"]) for t in st.tasks if t.coords["seed"] < 2}
    points, todo = replay(st, results)
    assert [p.coords for p in points] == [{"skin": 0.8}, {"skin": 1.0}] and not todo
    out = dataset_variables(st, points)
    assert out["n_seeds"].dims == ("skin",) and list(out["n_seeds"].values) == [2, 2]
    met = out["target_met"]
    assert list(met.attrs["flag_values"]) == [-2, -1, 0, 1] and list(met.values) == [1, 1]
    assert met.attrs["flag_meanings"].split() == ["failed", "incomplete", "stopped_at_max_seeds", "met"]


def test_a_window_from_zero_and_the_default_max_seeds(tmp_path):
    text = BASE.format(strain=0.5, lo=3, hi=8, rel=0.05).replace('quantity = "peak"', 'quantity = "plateau"')
    st = load_study(write_study(tmp_path, text.replace("relative_error = 0.05", "relative_error = 0.05\n"
                                                       "window = [0.0, 0.3]").replace("max_seeds = 8\n", ""), "w"))
    assert st.accuracy.max_seeds == 30 and st.accuracy.targets[0].window == (0.0, 0.3)
    # the window is what the target measures: the plateau over strain 0 ... 0.3 only
    ds = xr.Dataset({"sigma_xy": ("strain", [1.0, 2.0, 3.0, 100.0])}, coords={"strain": [0.0, 0.1, 0.2, 0.4]})
    assert st.accuracy.targets[0].measure(ds) == pytest.approx(2.0)


def test_claims_unresolved_get_no_seeds_unless_the_study_asks_for_it(tmp_path):
    """With targets met and ``resolve_claims`` false, an unresolved claim adds no round."""
    from tests.pipeline.test_claims import GREATER, RESOLVE, _task_ds

    target = '[[accuracy.target]]\nquantity = "peak"\nvariable = "sigma_xy"\nrelative_error = 0.9\n'
    on = RESOLVE.format(claims=GREATER, strain=0.6, hi=10) + target
    off = on.replace("resolve_claims = true", "resolve_claims = false")
    wide = [5.0, 7.0, 3.0]
    for text, more in ((off, False), (on, True)):
        st = load_study(write_study(tmp_path, text, "r"))
        results = {t.hash: _task_ds(wide[t.coords["seed"]]) for t in st.tasks if t.coords["seed"] < 2}
        points, todo = replay(st, results)
        assert bool(todo) == more, text
    lines = describe(points, ())
    assert any("seed(s) after 2 round(s) (for the claims)" in line for line in lines), lines


# --- malformed targets: refused before anything runs -----------------------------------------

TARGET = '[[accuracy.target]]\nquantity = "peak"\nvariable = "sigma_xy"\nrelative_error = 0.05\n'
BAD = [
    ("unknown accuracy key", lambda s: s.replace("min_seeds = 3", "min_seed = 3"), "accuracy.min_seed", "min_seeds"),
    ("min_seeds 1", lambda s: s.replace("min_seeds = 3", "min_seeds = 1"), "accuracy.min_seeds", "write min_seeds = 3"),
    ("max_seeds 1", lambda s: s.replace("max_seeds = 8", "max_seeds = 1"), "accuracy.max_seeds", "write max_seeds = 30"),
    ("min_seeds float", lambda s: s.replace("min_seeds = 3", "min_seeds = 3.5"), "accuracy.min_seeds", "whole"),
    ("max below min", lambda s: s.replace("max_seeds = 8", "max_seeds = 2"), "accuracy.max_seeds", "min_seeds"),
    ("max huge", lambda s: s.replace("max_seeds = 8", "max_seeds = 100000"), "accuracy.max_seeds", "1000"),
    ("seed axis too", lambda s: s.replace("chain_stiffness = [5.0, 10.0]", "chain_stiffness = [5.0]\nseed = [0, 1]"),
     "sweep.seed", "remove seed"),
    ("seed in cases", lambda s: s.replace("chain_stiffness = [5.0, 10.0]",
                                          "cases = [{seed = 0, rate = 0.1}, {seed = 1, rate = 0.2}]"),
     "sweep.cases", "remove seed"),
    ("unknown target key", lambda s: s.replace("relative_error = 0.05", "relative_eror = 0.05"),
     "accuracy.target[0].relative_eror", "relative_error"),
    ("unknown quantity", lambda s: s.replace('quantity = "peak"', 'quantity = "peek"'),
     "accuracy.target[0].quantity", "did you mean 'peak'"),
    ("quantity not a string", lambda s: s.replace('quantity = "peak"', "quantity = 3"),
     "accuracy.target[0].quantity", "use one of"),
    ("variable not recorded", lambda s: s.replace('variable = "sigma_xy"', 'variable = "pressure"'),
     "accuracy.target[0].variable", "no task of this study records that variable"),
    ("misspelt variable", lambda s: s.replace('variable = "sigma_xy"', 'variable = "sigma_yx"'),
     "accuracy.target[0].variable", "sigma_xy"),
    ("profile variable", lambda s: s.replace('variable = "sigma_xy"', 'variable = "v_x"'),
     "accuracy.target[0].variable", "not a time series"),
    ("both errors", lambda s: s.replace("relative_error = 0.05", "relative_error = 0.05\nabsolute_error = 0.1"),
     "accuracy.target[0]", "exactly one"),
    ("no error", lambda s: s.replace("relative_error = 0.05", ""), "accuracy.target[0]", "exactly one"),
    ("relative zero", lambda s: s.replace("relative_error = 0.05", "relative_error = 0.0"),
     "accuracy.target[0].relative_error", "between 0 and 1"),
    ("relative above one", lambda s: s.replace("relative_error = 0.05", "relative_error = 3.0"),
     "accuracy.target[0].relative_error", "between 0 and 1"),
    ("relative nan", lambda s: s.replace("relative_error = 0.05", "relative_error = nan"),
     "accuracy.target[0].relative_error", "between 0 and 1"),
    ("absolute negative", lambda s: s.replace("relative_error = 0.05", "absolute_error = -0.1"),
     "accuracy.target[0].absolute_error", "positive"),
    ("absolute zero", lambda s: s.replace("relative_error = 0.05", "absolute_error = 0.0"),
     "accuracy.target[0].absolute_error", "positive"),
    ("resolve without claims", lambda s: s.replace("max_seeds = 8", "max_seeds = 8\nresolve_claims = true"),
     "accuracy.resolve_claims", "no [[claim]] to resolve"),
    ("absolute inf", lambda s: s.replace("relative_error = 0.05", "absolute_error = inf"),
     "accuracy.target[0].absolute_error", "positive"),
    ("relative as string", lambda s: s.replace("relative_error = 0.05", 'relative_error = "3%"'),
     "accuracy.target[0].relative_error", "between 0 and 1"),
    ("plateau without window", lambda s: s.replace('quantity = "peak"', 'quantity = "plateau"'),
     "accuracy.target[0].window", "add window = [2.0, 3.0]"),
    ("crossing without level", lambda s: s.replace('quantity = "peak"\nvariable = "sigma_xy"',
                                                   'quantity = "crossing"\nvariable = "f_perp"'),
     "accuracy.target[0].level", "add level = 0.5"),
    ("level on a peak", lambda s: s.replace("relative_error = 0.05", "relative_error = 0.05\nlevel = 0.5"),
     "accuracy.target[0].level", "takes no level"),
    ("window after the run", lambda s: s.replace("relative_error = 0.05", "relative_error = 0.05\nwindow = [2.0, 3.0]"),
     "accuracy.target[0].window", "after the end"),
    ("window reversed", lambda s: s.replace("relative_error = 0.05", "relative_error = 0.05\nwindow = [0.4, 0.1]"),
     "accuracy.target[0].window", "low < high"),
    ("no target", lambda s: s[:s.index("[[accuracy.target]]")], "accuracy.target", "at least one"),
    ("duplicated target", lambda s: s + TARGET, "accuracy.target", "twice"),
    ("accuracy not a table", lambda s: 'accuracy = "3%"\n' + s[:s.index("[accuracy]")],
     "accuracy", "must be a table"),
]


@pytest.mark.parametrize("label, mutate, field, fix", BAD, ids=[b[0] for b in BAD])
def test_malformed_targets_are_refused_with_field_and_fix(tmp_path, label, mutate, field, fix):
    text = mutate(BASE.format(strain=0.5, lo=3, hi=8, rel=0.05))
    path = write_study(tmp_path, text, "bad")
    with pytest.raises(StudyError) as err:
        load_study(path)
    msg = str(err.value)
    assert f"{field} = " in msg or f"{field}: " in msg, msg
    assert "Fix:" in msg and re.search(re.escape(fix) + r"(?!\d)", msg), msg  # "= 3" is not "= 30"


def test_a_malformed_target_exits_2_and_leaves_the_store_untouched(tmp_path, capsys):
    out = tmp_path / "store"
    good = _study(tmp_path, name="good")
    assert main(["run", good, "--out", str(out), "--scheduler", "sync", "--quiet", "--no-plot"]) == 0
    before = {f: os.path.getmtime(os.path.join(r, f)) for r, _, fs in os.walk(out) for f in fs}
    bad = write_study(tmp_path, BASE.format(strain=0.5, lo=3, hi=8, rel=0.05).replace("relative_error = 0.05",
                                                                                      "relative_error = -1"), "good")
    assert main(["run", bad, "--out", str(out), "--scheduler", "sync", "--quiet"]) == 2
    assert "accuracy.target[0].relative_error" in capsys.readouterr().err
    after = {f: os.path.getmtime(os.path.join(r, f)) for r, _, fs in os.walk(out) for f in fs}
    assert after == before


# --- running ----------------------------------------------------------------------------------

def test_an_accuracy_study_records_its_seeds_errors_and_targets(tmp_path, capsys):
    path = _study(tmp_path, strain=0.5, lo=3, hi=6, rel=0.03,
                  extra='[[accuracy.target]]\nquantity = "peak_strain"\nvariable = "sigma_xy"\nabsolute_error = 0.05\n'
                        '[[plot]]\nstyle = "peaks"\nx = "chain_stiffness"\nspread = "seed"\n')
    out = str(tmp_path / "store")
    assert main(["run", path, "--out", out, "--scheduler", "sync", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "accuracy targets met at" in text and "seed(s) done" in text
    with xr.open_dataset(os.path.join(out, "acc.nc")) as ds:
        ds = ds.load()
    n = ds.n_seeds.values
    assert ((n >= 3) & (n <= 6)).all() and ds.sizes["seed"] == n.max()
    done = (ds.task_status == 1).sum("seed").values
    assert np.array_equal(done, n)  # exactly the seeds the rounds asked for, no more
    assert ((ds.task_status == 2) == (ds.seed >= ds.n_seeds)).all()  # the rest: not needed
    peak = an.peak(ds.sigma_xy)
    spread = an.seed_spread(peak["value"])
    assert np.allclose(ds.sigma_xy_peak, spread["mean"]) and np.allclose(ds.sigma_xy_peak_error, spread["sem"])
    assert np.allclose(ds.sigma_xy_peak_strain_error, an.seed_spread(peak["at"])["sem"])
    met = (ds.sigma_xy_peak_error <= 0.03 * abs(ds.sigma_xy_peak)) & (ds.sigma_xy_peak_strain_error <= 0.05)
    assert np.array_equal(ds.target_met.values == 1, met.values)
    assert np.array_equal(ds.target_met.values == 0, (~met & (ds.n_seeds == 6)).values)  # stopped at the maximum
    assert ds.sigma_xy_peak_error.attrs["target_relative_error"] == 0.03
    assert ds.sigma_xy_peak_strain_error.attrs["units"] == "1" and ds.sigma_xy_peak_error.attrs["long_name"]
    assert "sigma_xy" in ds.attrs["accuracy_targets"] and ds.attrs["complete"] == 1
    assert os.path.exists(os.path.join(out, "figures", "acc-peaks0.png"))
    st = cli("status", path, "--out", out)
    assert st.returncode == 0 and "chain_stiffness=5.0:" in st.stdout and "[relative error <= 0.03]" in st.stdout
    # its tasks are the fixed-seed study's: listing the same seeds reuses every one of them
    fixed = write_study(tmp_path, BASE.format(strain=0.5, lo=3, hi=6, rel=0.03).split("[accuracy]")[0]
                        .replace("chain_stiffness = [5.0, 10.0]", "chain_stiffness = [5.0]\nseed = [0, 1, 2]"), "fixed")
    r = run_study(load_study(fixed), out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert r["computed"] == 0 and r["skipped"] == 3


def test_a_rerun_computes_nothing_and_a_looser_target_reuses_the_seeds(tmp_path):
    path = _study(tmp_path, lo=2, hi=6, rel=0.001)  # unreachable: every point goes to max_seeds
    out = str(tmp_path / "store")
    r1 = run_study(load_study(path), out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert r1["computed"] == 12 and all(p.state == "max_seeds" for p in r1["accuracy"])
    r2 = run_study(load_study(path), out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert r2["computed"] == 0
    loose = _study(tmp_path, lo=2, hi=6, rel=0.5, name="acc")
    r3 = run_study(load_study(loose), out, scheduler="sync", quiet=True, plot=False, log=lambda *a: None)
    assert r3["computed"] == 0 and all(p.state == "met" and p.planned == 2 for p in r3["accuracy"])
    with xr.open_dataset(os.path.join(out, "acc.nc")) as ds:
        assert ds.sizes["seed"] == 2  # the seeds it did not need are not in its dataset


def test_sigkill_during_the_rounds_then_resume_equals_uninterrupted(tmp_path):
    """Killed once the second round has started (more task files than round 0 has tasks); the
    rest (at least 11 tasks of ~0.2 s each) cannot finish within the 50 ms polling interval, so
    the kill always lands mid-study, whatever the machine's speed within reason."""
    path = _study(tmp_path, strain=8.0, lo=2, hi=8, rel=0.001)  # rounds of 4, 4, 8 tasks of ~0.2 s
    with open(path) as fh:
        text = fh.read().replace("n_particles = 64", "n_particles = 256")
    with open(path, "w") as fh:
        fh.write(text)
    ref = str(tmp_path / "ref")
    assert cli("run", path, "--out", ref, "--scheduler", "sync", "--quiet", "--no-plot").returncode == 0
    out = str(tmp_path / "killed")
    proc = _start(path, out, "--scheduler", "local", "--workers", "1")
    tasks_dir = os.path.join(out, "tasks")

    def n_files():
        return len([f for f in os.listdir(tasks_dir) if f.endswith(".nc") and not f.startswith(".tmp")]) \
            if os.path.isdir(tasks_dir) else 0

    _wait_for(lambda: n_files() >= 5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 5 <= n_files() < 16
    r = cli("run", path, "--out", out, "--scheduler", "threads", "--workers", "2", "--quiet", "--no-plot")
    assert r.returncode == 0, r.stderr
    assert n_files() == 16
    _same(_values(os.path.join(ref, "acc.nc")), _values(os.path.join(out, "acc.nc")))
