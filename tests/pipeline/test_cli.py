"""The ``chainshear`` command's bench files: ``bench --threads ... --save`` keeps every round with its
provenance, never over an existing file, and ``bench --pool`` pools saved invocations."""

import json

import pytest

from chainshear.pipeline.cli import BENCH_FORMAT, main


#: what a fake ``thread_scaling`` returns: one scene, one round
ONE_ROUND = [{"scene": "N = 4096, no chain", "n": 4096, "walls": {1: [1.0], 2: [0.6]},
              "efficiency_rounds": [0.8], "alike_rounds": [True], "vs_lammps_rounds": [2.1]}]


@pytest.fixture
def fake_scaling(monkeypatch):
    """``engine.bench.thread_scaling`` replaced by one that records its calls and returns fixed
    rows (the real one takes minutes; tests/engine/test_bench.py runs it)."""
    import chainshear.engine.bench as bench

    calls = []

    def thread_scaling(**kw):
        calls.append(kw)
        return [{"scene": "N = 4096, no chain", "n": 4096, "walls": {1: [1.0, 1.1], 2: [0.6, 0.7]},
                 "efficiency_rounds": [0.8, 0.6], "alike_rounds": [True, False], "vs_lammps_rounds": [2.1, 1.9]}]

    monkeypatch.setattr(bench, "thread_scaling", thread_scaling)
    return calls


def test_bench_save_writes_every_round_with_its_provenance_and_never_over_a_file(tmp_path, fake_scaling, capsys):
    path = str(tmp_path / "b.json")
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--repeat", "2", "--save", path]) == 0
    doc = json.load(open(path))
    assert doc["format"] == BENCH_FORMAT and doc["rows"][0]["efficiency_rounds"] == [0.8, 0.6]
    assert doc["rows"][0]["walls"] == {"1": [1.0, 1.1], "2": [0.6, 0.7]}
    assert {"git_commit", "created", "host", "cpu", "cpus", "python", "chainshear_version", "argv"} <= set(doc)
    assert len(fake_scaling) == 1 and fake_scaling[0]["sizes"] == (4096,) and fake_scaling[0]["repeat"] == 2
    before = open(path).read()
    # an existing file: refused before anything runs, and left as it was
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--save", path]) == 2
    assert len(fake_scaling) == 1 and open(path).read() == before
    err = capsys.readouterr().err
    assert f"--save {path}" in err and "exists" in err and "Fix:" in err
    assert main(["bench", "--save", str(tmp_path / "c.json")]) == 2  # only --threads saves rounds
    assert "--threads" in capsys.readouterr().err and not (tmp_path / "c.json").exists()


def test_bench_pool_reads_saved_invocations_and_refuses_other_files(tmp_path, fake_scaling, capsys):
    a, b = str(tmp_path / "a.json"), str(tmp_path / "b.json")
    for p in (a, b):
        assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--save", p]) == 0
    capsys.readouterr()
    assert main(["bench", "--pool", a, b]) == 0
    out = capsys.readouterr().out
    line = next(s for s in out.splitlines() if s.strip().startswith("N = 4096, no chain"))
    assert line.split()[5:7] == ["2", "4"]  # two invocations, four rounds
    assert "2/4: 80 % met" in line and "2.10x met" in line
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"rows": []}))
    assert main(["bench", "--pool", a, str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "Fix:" in err


def test_bench_scene_choice_reaches_the_bench_and_contradictions_are_refused(tmp_path, fake_scaling, capsys):
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--chain-only"]) == 0
    assert fake_scaling[-1]["chains"] is True and fake_scaling[-1]["chain_free"] is False
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--no-chain"]) == 0
    assert fake_scaling[-1]["chains"] is False and fake_scaling[-1]["chain_free"] is True
    calls = len(fake_scaling)
    assert main(["bench", "--threads", "1,2", "--no-chain", "--chain-only"]) == 2
    assert "--chain-only" in capsys.readouterr().err
    # --pool runs nothing: given with --threads it is refused rather than silently only pooling
    a = str(tmp_path / "a.json")
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--save", a]) == 0
    calls += 1
    capsys.readouterr()
    assert main(["bench", "--pool", a, "--threads", "1,2"]) == 2
    err = capsys.readouterr().err
    assert "--pool" in err and "Fix:" in err and len(fake_scaling) == calls


def test_bench_save_names_the_commit_its_runs_started_from_and_a_failed_bench_saves_nothing(tmp_path, monkeypatch,
                                                                                            capsys):
    """The saved commit is the tree's when the bench began (the code its runs imported), not
    the tree's when it ended; a bench that stops (its engine's source changed under it, or a
    side-by-side process failed) exits 1 and saves nothing."""
    import chainshear.engine.bench as bench
    import chainshear.pipeline.runner as runner

    state = {"commit": "a" * 40}
    monkeypatch.setattr(runner, "_git_commit", lambda where=None: state["commit"])

    def edited_during(**kw):
        state["commit"] = "a" * 40 + "+dirty"  # the tree edited while the runs went on
        return ONE_ROUND

    monkeypatch.setattr(bench, "thread_scaling", edited_during)
    path = tmp_path / "b.json"
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--save", str(path)]) == 0
    assert json.load(open(path))["git_commit"] == "a" * 40

    def stopped(**kw):
        raise RuntimeError("the engine's source changed during the bench (...). Fix: leave engine/ unchanged")

    monkeypatch.setattr(bench, "thread_scaling", stopped)
    capsys.readouterr()
    other = tmp_path / "c.json"
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--save", str(other)]) == 1
    err = " ".join(capsys.readouterr().err.split())  # (the message is wrapped)
    assert "source changed" in err and "nothing saved" in err and not other.exists()


def test_a_bench_saved_under_a_name_taken_during_its_run_goes_beside_that_file(tmp_path, monkeypatch, capsys):
    """The name given to ``--save`` is checked free before the runs; if another bench saves
    there meanwhile, this one's rounds go to ``<name>-2.json`` and the other file is left as it was."""
    import chainshear.engine.bench as bench

    path = tmp_path / "b.json"

    def another_saves_meanwhile(**kw):
        path.write_text("another bench's rounds")
        return ONE_ROUND

    monkeypatch.setattr(bench, "thread_scaling", another_saves_meanwhile)
    assert main(["bench", "--threads", "1,2", "--sizes", "4096", "--save", str(path)]) == 0
    assert path.read_text() == "another bench's rounds"
    assert json.load(open(tmp_path / "b-2.json"))["rows"][0]["efficiency_rounds"] == [0.8]
    assert "b-2.json" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b-2.json", "b.json"]  # no temporary file left
