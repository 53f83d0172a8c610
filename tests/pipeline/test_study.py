"""Study files: expansion into tasks, and refusal of bad input before anything runs."""

import os

import pytest

from chainshear.pipeline import StudyError, load_study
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
    "bad_plot": ('[[plot]]\nkind = "line"', "plot[0].kind", "did you mean 'lines'"),
    "typo_plot_key": ('[[plot]]\ny = "sigma_xy"\nxlims = [0, 1]', "plot[0].xlims", "did you mean 'xlim'"),
    "peaks_without_x": ('[sweep]\nseed = [0, 1]\n[[plot]]\nkind = "peaks"', "plot[0].x", "add x = one of seed"),
    "peaks_x_not_a_dim": ('[sweep]\nseed = [0, 1]\n[[plot]]\nkind = "peaks"\nx = "rate"', "plot[0].x", "use one of seed"),
    "bad_frame": ('[[plot]]\nkind = "beads"\nframe = "bead"', "plot[0].frame", "'driven'"),
    "bad_drag_law": ('kind = "pulled_chain"\n[scene]\ndrag_law = "projectd"', "drag_law", '"projected"'),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_study_is_refused_with_a_clear_message(tmp_path, case):
    text, field, hint = BAD[case]
    path = write_study(tmp_path, text, case)
    with pytest.raises(StudyError) as err:
        load_study(path)
    msg = str(err.value)
    assert field in msg and hint in msg


def test_bad_study_on_the_command_line_changes_nothing(tmp_path):
    out = tmp_path / "store"
    good = write_study(tmp_path, "[scene]\nn_particles = 128\n[scene.protocol]\nstrain = 0.1", "good")
    r = cli("run", good, "--out", str(out), "--scheduler", "sync", "--quiet", "--no-plot")
    assert r.returncode == 0, r.stderr
    before = sorted(os.listdir(out / "tasks"))
    for case in sorted(BAD):
        text, field, _ = BAD[case]
        path = write_study(tmp_path, text, case)
        r = cli("run", good, path, "--out", str(out), "--scheduler", "sync", "--quiet")
        assert r.returncode == 2, (case, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr and r.stderr.startswith("error:"), r.stderr
        assert field in r.stderr.replace("\n", " ")
        assert r.stdout == ""  # nothing ran: not even the good study given first
    assert sorted(os.listdir(out / "tasks")) == before
