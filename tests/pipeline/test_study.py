"""Study files: expansion into tasks, and refusal of bad input before anything runs."""

import os

import tomllib

import pytest

from chainshear.pipeline import StudyError, load_study, parse_study
from tests.pipeline.conftest import cli, write_study


def test_grid_expansion_and_shared_packings(small_study):
    st = load_study(small_study)
    assert [d for d, _ in st.dims] == ["chain_length", "rate"]
    assert len(st.tasks) == 4 and len({t.hash for t in st.tasks}) == 4
    # tasks that differ only in rate share one prepared sample
    by_length = {}
    for t in st.tasks:
        by_length.setdefault(t.coords["chain_length"], set()).add(t.packing_hash)
    assert all(len(v) == 1 for v in by_length.values())
    assert by_length[0] != by_length[10]


def test_zip_and_cases(tmp_path):
    st = load_study(write_study(tmp_path, """
        [scene]
        n_particles = 128
        [sweep]
        rate = [0.01, 0.05]
        final_strain = [0.5, 1.0]
        seed = [0, 1, 2]
        zip = [["rate", "final_strain"]]
        """))
    assert [d for d, _ in st.dims] == ["rate", "seed"] and len(st.tasks) == 6
    assert st.extra_coords["final_strain"] == ("rate", [0.5, 1.0])
    st2 = load_study(write_study(tmp_path, """
        [scene]
        n_particles = 128
        [sweep]
        cases = [{rate = 0.01, chain_length = 0}, {rate = 0.05, chain_length = 10}]
        """, "c"))
    assert st2.dims == [("case", [0, 1])] and st2.tasks[1].scene["chains"]["length"] == 10


def test_a_zipped_axis_may_repeat_values_along_its_groups_dimension(tmp_path):
    """Two rates run to the same final strain.  Only the axis that names the dimension (the
    group's first in [sweep]) must list distinct values."""
    st = load_study(write_study(tmp_path, """
        [scene]
        n_particles = 128
        [sweep]
        rate = [0.01, 0.02, 0.05]
        final_strain = [0.5, 0.5, 1.0]
        zip = [["rate", "final_strain"]]
        """))
    assert st.dims == [("rate", [0.01, 0.02, 0.05])] and len({t.hash for t in st.tasks}) == 3
    assert [t.scene["protocol"]["strain"] for t in st.tasks] == [0.5, 0.5, 1.0]
    with pytest.raises(StudyError, match="sweep.rate.*repeated"):
        load_study(write_study(tmp_path, """
            [scene]
            n_particles = 128
            [sweep]
            rate = [0.01, 0.01]
            final_strain = [0.5, 1.0]
            zip = [["rate", "final_strain"]]
            """, "leader_repeats"))


def test_dt_fraction_gives_each_task_the_step_of_its_own_bound(tmp_path):
    """The paper's studies set numerics.dt_fraction: each task's scene (and hash) carries the
    resolved dt, so a chain-free task and a chain task get different steps, and the tasks are the
    very ones a study giving those steps directly would run (one store computes them once)."""
    from chainshear.engine import Chains, Scene, dt_bound

    st = load_study(write_study(tmp_path, """
        [scene]
        n_particles = 256
        [scene.numerics]
        dt_fraction = 0.6
        [sweep]
        chain_length = [0, 8]
        """))
    dts = [t.scene["numerics"]["dt"] for t in st.tasks]
    assert dts[0] == 0.02 and dts[1] == 0.01
    assert dts[1] <= 0.6 * dt_bound(Scene(n_particles=256, chains=Chains(count=1, length=8)))
    assert all("dt_fraction" not in t.scene["numerics"] for t in st.tasks)
    direct = load_study(write_study(tmp_path, """
        [scene]
        n_particles = 256
        [sweep]
        chain_length = [0, 8]
        dt = [0.02, 0.01]
        zip = [["chain_length", "dt"]]
        """, "direct"))
    assert [t.hash for t in st.tasks] == [t.hash for t in direct.tasks]


def test_any_scene_field_by_dotted_path(tmp_path):
    st = load_study(write_study(tmp_path, """
        [scene]
        n_particles = 256
        [scene.chains]
        length = 10
        [sweep]
        "chains.bead_radius" = [1.0, 1.2]
        """))
    assert [t.scene["chains"]["bead_radius"] for t in st.tasks] == [1.0, 1.2]
    assert st.dims[0][0] == "chains_bead_radius"


BAD = {
    "typo_top": ('scen = {}', "scen", "did you mean 'scene'"),
    "typo_scene": ('[scene]\nn_particle = 100', "n_particle", "did you mean 'n_particles'"),
    "wrong_type": ('[scene]\nn_particles = "many"', "n_particles", "whole number"),
    "nan": ('[scene.protocol]\nrate = nan', "protocol.rate", "finite"),
    "negative_rate": ('[scene]\nn_particles = 128\n[sweep]\nrate = [0.01, -0.05]', "protocol.rate", "positive"),
    "empty_sweep": ('[sweep]\nseed = []', "sweep.seed", "empty"),
    "unknown_axis": ('[sweep]\nchain_lenght = [1, 2]', "chain_lenght", "did you mean 'chain_length'"),
    "dt_too_big": ('[scene]\nn_particles = 128\n[scene.numerics]\ndt = 0.05', "numerics.dt", "stability"),
    "unplaceable": ('[scene]\nn_particles = 1024\n[sweep]\nchain_length = [10, 400]', "chains.length", "do not fit"),
    "not_toml": ('[scene\nn = 1', "", "not valid TOML"),
    "bad_plot": ('[scene]\nn_particles = 128\n[[plot]]\nstyle = "line"', "plot[0].style", "did you mean 'lines'"),
    "plot_kind_renamed": ('[scene]\nn_particles = 128\n[[plot]]\nkind = "peaks"', "plot[0].kind", "write style = 'peaks'"),
    "typo_plot_key": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nxlims = [0, 1]', "plot[0].xlims", "did you mean 'xlim'"),
    "peaks_without_x": ('[sweep]\nseed = [0, 1]\n[[plot]]\nstyle = "peaks"', "plot[0].x", "add x = one of seed"),
    "peaks_x_not_a_dim": ('[sweep]\nseed = [0, 1]\n[[plot]]\nstyle = "peaks"\nx = "rate"', "plot[0].x", "use one of seed"),
    "bad_frame": ('kind = "pulled_chain"\n[scene]\nlength = 10\n[[plot]]\nstyle = "beads"\nframe = "bead"', "plot[0].frame", "'driven'"),
    "bad_drag_law": ('kind = "pulled_chain"\n[scene]\ndrag_law = "projectd"', "drag_law", '"projected"'),
    # [[plot]] tables: every key and value, the selection against the sweep's own axes
    "sel_typo": ('[sweep]\nseed = [0, 1]\n[[plot]]\ny = "sigma_xy"\nsel = { sed = 0 }', "plot[0].sel.sed",
                 "did you mean 'seed'"),
    "sel_off_axis": ('[sweep]\nseed = [0, 1]\n[[plot]]\ny = "sigma_xy"\nsel = { seed = 5 }', "plot[0].sel.seed",
                     "use one of [0, 1]"),
    "sel_string": ('[sweep]\nchain_stiffness = [5.0, 10.0]\n[[plot]]\ny = "sigma_xy"\nsel = { chain_stiffness = "5" }',
                   "plot[0].sel.chain_stiffness", "expected a number"),
    "sel_no_sweep": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nsel = { seed = 0 }', "plot[0].sel.seed",
                     "drop sel"),
    "sel_not_table": ('[sweep]\nseed = [0, 1]\n[[plot]]\ny = "sigma_xy"\nsel = 0', "plot[0].sel", "sel = { seed = 0 }"),
    "empty_xlim": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nxlim = []', "plot[0].xlim", "two finite numbers"),
    "reversed_ylim": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nylim = [2.0, 1.0]', "plot[0].ylim", "low < high"),
    "log_from_zero": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nlogx = true\nxlim = [0.0, 1.0]', "plot[0].xlim", "log axis"),
    "logx_not_bool": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nlogx = "yes"', "plot[0].logx", "true or false"),
    "title_not_string": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\ntitle = 3', "plot[0].title", "expected a string"),
    "y_not_recorded": ('[scene]\nn_particles = 128\n[[plot]]\ny = "f_perp"', "plot[0].y", "no task of this study records"),
    "y_typo": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_yx"', "plot[0].y", "did you mean 'sigma_xy'"),
    "profile_at_list_of_text": ('[scene.observables]\nvelocity_profile = { every = 0.5 }\n[[plot]]\nstyle = "profile"\n'
                                'at = ["end"]', "plot[0].at", "finite number"),
    # the study as a whole
    "empty_file": ('', "scene", "nothing to run"),
    "only_a_name": ('name = "x"', "scene", "nothing to run"),
    # sizes and run lengths beyond reason
    "huge_n": ('[scene]\nn_particles = 1e300', "n_particles", "beyond this engine's range"),
    "huge_strain": ('[scene]\nn_particles = 128\n[scene.protocol]\nstrain = 1e300', "protocol.strain", "time steps"),
    "huge_duration": ('kind = "pulled_chain"\n[scene]\nduration = 1e300', "duration", "time steps"),
    "cadence_past_the_run": ('[scene]\nn_particles = 128\n[scene.observables]\nsigma_xy = { every = 10.0 }',
                             "observables.sigma_xy.every", "longer than the whole run"),
    "at_past_the_run": ('[scene]\nn_particles = 128\n[scene.observables]\nf_perp = { at = [1.0, 9.0] }\n'
                        '[scene.chains]\nlength = 8', "observables.f_perp.at", "past the end of the run"),
    "too_many_samples": ('[scene]\nn_particles = 128\n[scene.observables]\nsigma_xy = { every = 1e-9 }',
                         "observables.sigma_xy.every", "samples"),
    # types, special numbers, signs, lists
    "inf_in_sweep": ('[sweep]\nrate = [0.01, inf]', "sweep.rate", "finite"),
    "nan_in_sweep": ('[sweep]\nrate = [nan]', "sweep.rate", "finite"),
    "dt_and_dt_fraction": ('[scene.numerics]\ndt = 0.01\ndt_fraction = 0.6', "numerics.dt_fraction", "not both"),
    "dt_axis_and_dt_fraction": ('[scene.numerics]\ndt_fraction = 0.6\n[sweep]\ndt = [0.01, 0.02]',
                                "numerics.dt_fraction", "not both"),
    "dt_fraction_above_safety": ('[scene.numerics]\ndt_fraction = 0.95', "numerics.dt_fraction", "dt_safety"),
    "zero_rate": ('[scene.protocol]\nrate = 0.0', "protocol.rate", "positive"),
    "negative_n": ('[scene]\nn_particles = -5', "n_particles", "too few"),
    "bool_for_number": ('[scene]\nphi = true', "phi", "expected a number"),
    "table_for_number": ('[scene]\nphi = { a = 1 }', "phi", "expected a number"),
    "duplicate_values": ('[sweep]\nseed = [0, 1, 0]', "sweep.seed", "repeated"),
    "axis_not_a_list": ('[sweep]\nseed = 3', "sweep.seed", "must be a list"),
    "zip_unequal": ('[sweep]\nrate = [0.01, 0.05]\nfinal_strain = [1.0]\nzip = [["rate", "final_strain"]]',
                    "sweep.zip", "equal length"),
    "zip_unknown_axis": ('[sweep]\nrate = [0.01]\nzip = [["rate", "final_strain"]]', "sweep.zip", "not in the sweep"),
    "cases_not_same_axes": ('[sweep]\ncases = [{rate = 0.01}, {chain_length = 8}]', "sweep.cases", "same axes"),
    "cases_unknown_axis": ('[sweep]\ncases = [{rat = 0.01}]', "rat", "did you mean 'rate'"),
    "cases_empty": ('[sweep]\ncases = []', "sweep.cases", "non-empty"),
    "bad_kind": ('kind = "sheared"', "kind", "unknown study kind"),
    "checkpoint_negative": ('[scene]\nn_particles = 128\ncheckpoint_every = -1', "checkpoint_every", ""),
    # values the store could not write, or names it could not use as file names (before any task runs)
    "seed_beyond_32_bits": ('[scene]\nn_particles = 128\n[sweep]\nseed = [0, 2147483648]', "sweep.seed", "32-bit"),
    "seed_beyond_64_bits": ('[scene]\nn_particles = 128\n[sweep]\nseed = [0, 1180591620717411303424]', "sweep.seed",
                            "32-bit"),
    "int_axis_beyond_32_bits": ('[scene]\nn_particles = 128\n[sweep]\n"relax.max_steps" = [100, 4294967296]',
                                "sweep.relax.max_steps", "32-bit"),
    "case_beyond_32_bits": ('[scene]\nn_particles = 128\n[sweep]\ncases = [{seed = 3000000000}]', "sweep.cases[...].seed",
                            "32-bit"),
    "plot_name_with_a_path": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nname = "../../escape"',
                              "plot[0].name", "file name"),
    "plot_name_with_a_separator": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nname = "a/b"',
                                   "plot[0].name", "file name"),
    "plot_name_hidden": ('[scene]\nn_particles = 128\n[[plot]]\ny = "sigma_xy"\nname = ".hidden"', "plot[0].name",
                         "file name"),
    "study_name_dot_dot": ('name = ".."\n[scene]\nn_particles = 128', "name", "file name"),
    "study_name_with_a_separator": ('name = "a\\\\b"\n[scene]\nn_particles = 128', "name", "file name"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_study_is_refused_with_a_clear_message(tmp_path, case):
    text, field, hint = BAD[case]
    path = write_study(tmp_path, text, case)
    with pytest.raises(StudyError) as err:
        load_study(path)
    msg = str(err.value)
    assert field in msg and hint in msg


def test_bad_study_on_the_command_line_changes_nothing(tmp_path, capsys):
    """Every bad study of the table, given after a good one, through the command (in-process, as
    the console script calls it): exit code 2, the field named, nothing run or written."""
    from chainshear.pipeline.cli import main

    out = tmp_path / "store"
    good = write_study(tmp_path, "[scene]\nn_particles = 128\n[scene.protocol]\nstrain = 0.1", "good")
    assert main(["run", good, "--out", str(out), "--scheduler", "sync", "--quiet", "--no-plot"]) == 0
    before = sorted(os.listdir(out / "tasks"))
    capsys.readouterr()
    for case in sorted(BAD):
        text, field, _ = BAD[case]
        path = write_study(tmp_path, text, case)
        for cmd in (["run", good, path, "--out", str(out), "--scheduler", "sync", "--quiet"], ["validate", good, path]):
            assert main(cmd) == 2, case
            r = capsys.readouterr()
            assert "Traceback" not in r.err and r.err.startswith("error:"), r.err
            assert field in r.err.replace("\n", " "), (case, r.err)
            assert r.out == ""  # nothing ran or was estimated: not even the good study given first
    assert sorted(os.listdir(out / "tasks")) == before


def test_the_console_script_refuses_a_bad_study_with_exit_code_2(tmp_path):
    path = write_study(tmp_path, BAD["sel_off_axis"][0], "bad")
    r = cli("run", path, "--out", str(tmp_path / "store"))
    assert r.returncode == 2 and "plot[0].sel.seed" in r.stderr and not (tmp_path / "store").exists()


def test_validate_and_run_print_each_studys_estimated_cost(tmp_path, capsys):
    from chainshear.pipeline.cli import main

    path = write_study(tmp_path, "[scene]\nn_particles = 128\n[scene.protocol]\nstrain = 0.1\n[sweep]\nseed = [0, 1]", "c")
    assert main(["validate", path]) == 0
    text = capsys.readouterr().out
    assert "OK, 2 task(s)" in text and "particle-steps" in text and "core time" in text
    # 2 tasks x 128 particles x 400 steps
    assert "1.02e+05 particle-steps" in text
    assert main(["run", path, "--out", str(tmp_path / "s"), "--scheduler", "sync", "--quiet", "--no-plot"]) == 0
    assert "2 of 2 task(s) to compute, estimated 1.02e+05 particle-steps" in capsys.readouterr().out


def test_a_study_beyond_reason_is_refused_with_its_estimate(tmp_path, capsys):
    from chainshear.pipeline.cli import main

    # ~10x beyond the limits at any plausible engine speed (the estimate uses the measured speeds
    # in engine/sheared.py); validate first, so that a refusal that fails cannot start the run
    text = "[scene]\nn_particles = 4096\n[scene.protocol]\nstrain = 20000.0\nrate = 0.0001\n[sweep]\nseed = [0, 1]"
    path = write_study(tmp_path, text, "big")
    assert main(["validate", path]) == 2
    capsys.readouterr()
    assert main(["run", path, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "core time" in err and "--allow-expensive" in err and not (tmp_path / "s").exists()
    assert main(["validate", path, "--allow-expensive"]) == 0


@pytest.mark.parametrize("per_task_days, n_tasks, refused", [
    (8.0, 1, True),      # one task past the 7-day task limit, the study (8 days) within its 30
    (1.0, 40, True),     # every task within its limit, the study (40 days) past 30
    (6.9, 4, False),     # both within: 6.9 < 7 per task, 27.6 < 30 in all
    (7.0, 4, False),     # at the task limit exactly (not beyond it)
])
def test_each_cost_limit_refuses_on_its_own(per_task_days, n_tasks, refused):
    """The two limits of check_cost, each alone (the whole-study test above exceeds both)."""
    import dataclasses

    from chainshear.pipeline.study import MAX_STUDY_CORE_SECONDS, MAX_TASK_CORE_SECONDS, check_cost

    base = parse_study(tomllib.loads("[scene]\nn_particles = 128"), text="")
    task = base.tasks[0]
    tasks = [dataclasses.replace(task, hash=f"{k:016x}", packing_hash=f"p{k}", cost=(1.0, per_task_days * 86400.0, 0.0))
             for k in range(n_tasks)]
    study = dataclasses.replace(base, tasks=tasks)
    assert MAX_TASK_CORE_SECONDS == 7 * 86400 and MAX_STUDY_CORE_SECONDS == 30 * 86400
    if refused:
        with pytest.raises(StudyError) as err:
            check_cost(study)
        assert "--allow-expensive" in str(err.value) and "core time" in str(err.value)
        check_cost(study, allow_expensive=True)  # the override
    else:
        check_cost(study)


def test_a_figure_that_fails_after_the_run_is_an_error_and_the_data_stay(tmp_path, capsys, monkeypatch):
    from chainshear.pipeline import plotstyles, plots  # noqa: F401 -- plots registers the styles first,
    from chainshear.pipeline.cli import main  # or its import would undo the monkeypatch below

    def broken(ds, spec, **kw):
        raise ValueError("drawing failed on purpose")

    monkeypatch.setitem(plotstyles.STYLES, "lines", broken)
    path = write_study(tmp_path, "[scene]\nn_particles = 128\n[scene.protocol]\nstrain = 0.1\n[[plot]]\ny = "
                       '"sigma_xy"', "fig")
    out = tmp_path / "s"
    assert main(["run", path, "--out", str(out), "--scheduler", "sync", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "figure 0 (lines)" in err and "drawing failed on purpose" in err and "chainshear plot" in err
    assert (out / "fig.nc").exists()
    assert main(["plot", path, "--out", str(out)]) == 1


def test_several_studies_draw_their_figures_behind_the_next_one(tmp_path, capsys, monkeypatch):
    """With more than one study, ``run`` draws each study's figures in a background thread while
    the next one computes: every figure is still written and listed, in study order, and a
    figure that fails is still an error that names it, with the data kept."""
    from chainshear.pipeline import plotstyles, plots  # noqa: F401 -- plots registers the styles first,
    from chainshear.pipeline.cli import main  # or its import would undo the monkeypatch below

    text = '[scene]\nn_particles = 128\n[scene.protocol]\nstrain = 0.1\n[[plot]]\ny = "sigma_xy"\n'
    a, b = write_study(tmp_path, text, "first"), write_study(tmp_path, text.replace("0.1", "0.2"), "second")
    out = tmp_path / "s"
    assert main(["run", a, b, "--out", str(out), "--scheduler", "sync", "--quiet"]) == 0
    printed = capsys.readouterr().out
    figs = [line.split()[-1] for line in printed.splitlines() if line.strip().startswith("figure ")]
    assert [os.path.basename(f) for f in figs] == ["first-lines0.png", "second-lines0.png"]
    assert all(os.path.getsize(out / "figures" / f"{n}-lines0.{ext}") > 0 for n in ("first", "second")
               for ext in ("png", "pdf"))

    real = plotstyles.STYLES["lines"]

    def broken_for_second(ds, spec, **kw):
        if spec.get("title") == "broken":
            raise ValueError("drawing failed on purpose")
        return real(ds, spec, **kw)

    monkeypatch.setitem(plotstyles.STYLES, "lines", broken_for_second)
    c = write_study(tmp_path, text.replace("0.1", "0.3") + 'title = "broken"\n', "third")
    assert main(["run", a, c, "--out", str(out), "--scheduler", "sync", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "figure 0 (lines) of third" in err and "drawing failed on purpose" in err
    assert (out / "third.nc").exists()


# --- from the mutation sample of pipeline/study.py: [report], --seed-offset, --resolve-claims ----

TINY = """
[scene]
n_particles = 64
[scene.protocol]
rate = 0.2
strain = 0.2
[scene.observables]
sigma_xy = { every = 0.05 }
"""
CLAIM = """
[[claim]]
id = "c"
paper = "p"
source = "s"
relation = "greater"
quantity = "peak"
variable = "sigma_xy"
of = { seed_free = 1 }
than = 0.0
"""


def _parse(text, **kw):
    return parse_study(tomllib.loads(text), where="s.toml", text=text, **kw)


@pytest.mark.parametrize("report,field,words", [
    ('[report]\nsectoin = "x"\n', "report.sectoin", "did you mean 'section'"),
    ('[report]\nsection = ""\n', "report.section", "non-empty string"),
    ('[report]\nsection = 3\n', "report.section", "non-empty string"),
    ('[report]\nfigures = ["nope"]\n', "report.figures", "lines0"),
    ('[report]\nfigures = "lines0"\n', "report.figures", "list"),
    ('[report]\nfixed_seeds_study = "../x"\n', "report.fixed_seeds_study", "usable name"),
    ('report = 3\n', "report", "must be a table"),
])
def test_a_report_table_is_checked_key_by_key(report, field, words):
    text = (report if report.startswith("report =") else "") + TINY + '[[plot]]\nstyle = "lines"\ny = "sigma_xy"\n' + \
        ("" if report.startswith("report =") else report)
    with pytest.raises(StudyError) as err:
        _parse(text)
    assert field in str(err.value) and words in str(err.value) and "Fix:" in str(err.value), str(err.value)


def test_a_valid_report_table_is_kept():
    st = _parse(TINY + '[[plot]]\nstyle = "lines"\ny = "sigma_xy"\n[report]\nsection = "Mine"\nfigures = ["lines0"]\n'
                'fixed_seeds_study = "other"\nseed_spread_study = "spread"\n')
    assert st.report == {"section": "Mine", "figures": ["lines0"], "fixed_seeds_study": "other",
                         "seed_spread_study": "spread"}


def test_a_seed_offset_moves_the_seed_axis_cases_the_base_seed_and_a_plots_seed():
    sweep = TINY + "[sweep]\nseed = [0, 1]\nrate = [0.2, 0.3]\n"
    st = _parse(sweep, seed_offset=5)
    assert dict(st.dims)["seed"] == [5, 6] and sorted({t.scene["seed"] for t in st.tasks}) == [5, 6]
    cases = TINY + "[sweep]\ncases = [{seed = 0, rate = 0.2}, {seed = 2, rate = 0.3}]\n"
    assert [t.scene["seed"] for t in _parse(cases, seed_offset=3).tasks] == [3, 5]
    base = TINY.replace("n_particles = 64", "n_particles = 64\nseed = 4")
    assert _parse(base, seed_offset=3).tasks[0].scene["seed"] == 7
    assert _parse(TINY, seed_offset=3).tasks[0].scene["seed"] == 3  # the default seed 0, moved
    assert _parse(TINY).tasks[0].scene["seed"] == 0
    plotted = sweep + '[[plot]]\nstyle = "lines"\ny = "sigma_xy"\nsel = { seed = 1 }\n'
    assert _parse(plotted, seed_offset=5).plots[0]["sel"] == {"seed": 6}
    acc = TINY + "[sweep]\nrate = [0.2, 0.3]\n[accuracy]\nmin_seeds = 2\nmax_seeds = 3\n[[accuracy.target]]\n" \
        'quantity = "peak"\nvariable = "sigma_xy"\nrelative_error = 0.1\n'
    assert dict(_parse(acc, seed_offset=10).dims)["seed"] == [10, 11, 12]


def test_resolve_claims_turns_fixed_seeds_into_rounds_from_those_seeds():
    claim = CLAIM.replace("of = { seed_free = 1 }", "of = { rate = 0.3 }").replace("than = 0.0", "than = { rate = 0.2 }")
    text = TINY + "[sweep]\nrate = [0.2, 0.3]\nseed = [0, 1, 2]\n" + claim
    fixed, rounds = _parse(text), _parse(text, resolve_claims=8)
    assert rounds.accuracy is not None and rounds.accuracy.resolve_claims
    assert (rounds.accuracy.min_seeds, rounds.accuracy.max_seeds) == (3, 8)
    assert dict(rounds.dims)["seed"] == list(range(8))
    first = {t.hash for t in rounds.tasks if t.coords["seed"] < 3}
    assert first == {t.hash for t in fixed.tasks}  # its first round is the fixed-seed run: the same tasks
    moved = _parse(text.replace("seed = [0, 1, 2]", "seed = [4, 5]"), resolve_claims=6)
    assert dict(moved.dims)["seed"] == [4, 5, 6, 7, 8, 9] and moved.accuracy.min_seeds == 2
    assert _parse(TINY + "[sweep]\nrate = [0.2, 0.3]\n" + claim, resolve_claims=4).accuracy.min_seeds == 2
    assert _parse(TINY + "[sweep]\nseed = [0, 1]\n", resolve_claims=8).accuracy is None  # no claim: as it is
    with pytest.raises(StudyError, match="consecutive seeds"):
        _parse(text.replace("seed = [0, 1, 2]", "seed = [0, 2]"), resolve_claims=8)
    with pytest.raises(StudyError, match="fewer than the study's 3 seeds"):
        _parse(text, resolve_claims=2)
    with pytest.raises(StudyError, match="consecutive seeds"):
        _parse(TINY + "[sweep]\ncases = [{seed = 0, rate = 0.2}, {seed = 1, rate = 0.3}]\n" +
               CLAIM.replace("of = { seed_free = 1 }", "of = { case = 1 }").replace("than = 0.0", "than = { case = 0 }"),
               resolve_claims=8)


# --- from the second mutation sample of pipeline/study.py (2026-12-18) ------------------------

def test_the_32_bit_range_of_integer_values_at_both_ends():
    """Both limits of what a dataset coordinate holds are the limits of what is accepted: 2**31 - 1
    and -(2**31 - 1) pass the study's own check (a negative seed is then the scene's to refuse),
    2**31 and -2**31 do not."""
    ok = _parse(TINY + "[sweep]\nseed = [0, 2147483647]\n")
    assert dict(ok.dims)["seed"] == [0, 2147483647]
    with pytest.raises(StudyError, match="32-bit"):
        _parse(TINY + "[sweep]\nseed = [0, -2147483648]\n")
    with pytest.raises(StudyError) as err:
        _parse(TINY + "[sweep]\nseed = [0, -2147483647]\n")
    assert "must be >= 0" in str(err.value) and "32-bit" not in str(err.value)


def test_a_seed_offset_is_added_to_a_base_seed_and_leaves_cases_without_seeds():
    assert _parse(TINY.replace("n_particles = 64", "n_particles = 64\nseed = 5"), seed_offset=3).tasks[0].scene["seed"] == 8
    cases = _parse(TINY + "[sweep]\ncases = [{rate = 0.2}, {rate = 0.3}]\n", seed_offset=3)
    assert [t.scene["seed"] for t in cases.tasks] == [3, 3]


@pytest.mark.parametrize("plot,ok", [
    ('logy = true\nylim = [0.5, 2.0]', True), ('logy = true\nylim = [0.0, 2.0]', False),
    ('logy = true\nylim = [-1.0, 2.0]', False), ('logx = true\nxlim = [0.5, 2.0]', True),
    ('xlim = [1.0, 1.0]', False), ('xlim = [0.0, 1.0]', True),
])
def test_plot_ranges_and_log_axes(plot, ok):
    text = TINY + '[[plot]]\ny = "sigma_xy"\n' + plot + "\n"
    if ok:
        assert _parse(text).plots
    else:
        with pytest.raises(StudyError, match="plot\\[0\\]"):
            _parse(text)


def test_a_profile_plot_takes_numbers_and_a_list_of_strains():
    text = TINY.replace("sigma_xy = { every = 0.05 }", "velocity_profile = { every = 0.1 }") + \
        '[[plot]]\nstyle = "profile"\nat = [0.1, 0.2]\nbox_y = 0.5\n'
    assert _parse(text).plots[0]["at"] == [0.1, 0.2]


def test_the_base_scene_is_named_in_its_refusal_and_checkpoints_are_numbers():
    with pytest.raises(StudyError, match="task \\(the base scene\\)"):
        _parse("[scene]\nn_particles = 8\n")
    with pytest.raises(StudyError, match="checkpoint_every"):
        _parse("checkpoint_every = true\n" + TINY)


def test_a_sweep_over_strain_is_pointed_to_final_strain_and_report_keys_are_listed(tmp_path):
    with pytest.raises(StudyError, match="use final_strain"):
        _parse(TINY + "[sweep]\nstrain = [0.1, 0.2]\n")
    with pytest.raises(StudyError) as err:  # another dataset dimension: no final_strain to point to
        _parse(TINY + "[sweep]\ntime = [0.1, 0.2]\n")
    assert "use the dotted scene path" in str(err.value) and "final_strain" not in str(err.value)
    with pytest.raises(StudyError, match="valid keys are section"):
        _parse(TINY + "[report]\nzzzzzzzz = 1\n")
    with pytest.raises(StudyError, match="cannot read the study file"):
        load_study(str(tmp_path / "missing.toml"))


def test_resolving_claims_needs_a_list_of_seeds_and_takes_as_many_as_it_has():
    claim = CLAIM.replace("of = { seed_free = 1 }", "of = { rate = 0.3 }").replace("than = 0.0", "than = { rate = 0.2 }")
    text = TINY + "[sweep]\nrate = [0.2, 0.3]\nseed = [0, 1, 2]\n" + claim
    assert _parse(text, resolve_claims=3).accuracy.max_seeds == 3  # exactly its own seeds: allowed
    with pytest.raises(StudyError, match="sweep.seed"):
        _parse(text.replace("seed = [0, 1, 2]", "seed = 3"), resolve_claims=8)


def test_the_cost_on_several_workers_is_the_core_time_shared_out():
    from chainshear.pipeline.study import _duration, describe_cost, estimate

    st = _parse(TINY + "[sweep]\nseed = [0, 1, 2, 3]\n")
    e = estimate(st)
    assert f"(~{_duration(e['core_seconds'] / 2)} on 2 worker(s))" in describe_cost(st, 2)
    assert _duration(3599.5) == "60 min" and _duration(3600.0) == "1 h" and _duration(59.0) == "59 s"
    assert _duration(2 * 86400.0) == "2 days"
