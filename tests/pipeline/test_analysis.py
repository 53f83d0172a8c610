"""Analysis functions on synthetic data with known answers; plots and the report run end to end."""

import os

import numpy as np
import pytest
import xarray as xr

from chainshear.pipeline import analysis as an


def _curve():
    g = np.linspace(0, 4, 401)
    peaks = np.array([1.0, 3.0])
    at = np.array([0.5, 1.2])
    sig = 2.0 + peaks[:, None] * np.exp(-((g[None] - at[:, None]) / 0.3) ** 2)
    return xr.DataArray(sig, dims=("chain_length", "strain"), coords={"chain_length": [0, 64], "strain": g})


def test_peak_and_plateau():
    da = _curve()
    pk = an.peak(da)
    assert pk.value.values == pytest.approx([3.0, 5.0], abs=1e-3)
    assert pk.at.values == pytest.approx([0.5, 1.2], abs=0.011)
    assert an.plateau(da, (3.0, 4.0)).values == pytest.approx([2.0, 2.0], abs=1e-3)
    assert an.overshoot_ratio(da, (3.0, 4.0)).values == pytest.approx([1.5, 2.5], abs=1e-3)


def test_rise_exponent_recovers_a_power_law():
    g = np.linspace(0.01, 1, 100)
    da = xr.DataArray(np.stack([3 * g**2, 0.5 * g]), dims=("case", "strain"), coords={"strain": g})
    assert an.rise_exponent(da, (0.05, 0.5)).values == pytest.approx([2.0, 1.0], abs=1e-6)


def test_first_crossing_interpolates():
    g = np.linspace(0, 2, 201)
    da = xr.DataArray(1 - 0.5 * g, dims="strain", coords={"strain": g})
    assert float(an.first_crossing(da, 0.5)) == pytest.approx(1.0, abs=1e-6)


def test_decay_length_of_an_exponential_profile():
    Ly = 100.0
    y = (np.arange(50) + 0.5) * Ly / 50
    d = np.minimum(y, Ly - y)
    v = np.where(y > Ly / 2, 1.0, -1.0) * 3.0 * np.exp(-d / 4.0)
    fit = an.decay_length(xr.DataArray(v, dims="y", coords={"y": y}), Ly, (0, 20))
    assert float(fit.decay_length) == pytest.approx(4.0, rel=1e-6)
    assert float(fit.r2) == pytest.approx(1.0)


def test_demo_study_plots_and_report(tmp_path):
    from chainshear.pipeline import load_study, run_study
    from chainshear.pipeline.report import write_report

    st = load_study("studies/demo.toml")
    summary = run_study(st, str(tmp_path), scheduler="sync", quiet=True, log=lambda *a: None)
    assert summary["figures"] and all(p.endswith(".png") for p in summary["figures"])
    import os

    assert os.path.getsize(summary["figures"][0]) > 10_000
    text = open(write_report(None, str(tmp_path))).read()
    row = [line for line in text.splitlines() if line.startswith("| chain_raises_peak |")]
    assert len(row) == 1 and row[0].rstrip().endswith(("| **supported** |", "| **contradicted** |", "| unresolved |"))
    assert "![demo-lines0.png](figures/demo-lines0.png)" in text
    # the paper's studies named but not run: said so, not guessed
    text = open(write_report(["studies/demo.toml", "studies/fig1_chain_length.toml"], str(tmp_path))).read()
    assert "| fig1_chain_length | | | study fig1_chain_length not run | | not run |" in text


def test_band_distance_is_the_distance_from_the_sliding_plane():
    y = xr.DataArray([1.0, 50.0, 99.0], dims="chain")
    assert an.band_distance(y, 100.0).values.tolist() == [1.0, 50.0, 1.0]


def test_pulled_chain_studies_reproduce_the_papers_claims_in_the_report(tmp_path):
    """The real study files of Figs. 3d, 4c, 4d and the drag-law comparison, run and reported: a
    deterministic model, so every claim is decided (its single run is exact)."""
    from chainshear.pipeline import load_study, run_study
    from chainshear.pipeline.report import write_report

    names = ("fig3d_4cd_pulled", "claims_pulled_drag_law")
    for name in names:
        run_study(load_study(f"studies/{name}.toml"), str(tmp_path), scheduler="sync", quiet=True, plot=False,
                  log=lambda *a: None)
    text = open(write_report([f"studies/{n}.toml" for n in names], str(tmp_path))).read()
    verdict = {line.split("|")[1].strip(): line.split("|")[6].strip() for line in text.splitlines()
               if line.startswith("| ") and line.count("|") == 7 and not line.startswith("| claim ")}
    pulled = [c.id for c in load_study("studies/fig3d_4cd_pulled.toml").claims]
    assert len(pulled) == 9 and all(verdict[c] == "**supported**" for c in pulled), verdict
    assert verdict["softer_higher_projected"] == "**supported**"
    assert verdict["softer_higher_horizontal"] == "**contradicted**"  # the paper's formula read literally
    assert "| fig3d_4cd_pulled | 9 | 0.05 |" in text


def test_the_cost_table_states_the_time_steps_each_study_ran_at():
    """Read from the tasks' resolved scenes: [scene.numerics], a (zipped) dt axis, the kind's
    default; no study (a dataset this version cannot read) gives "?", not a guess."""
    import tomllib

    from chainshear.pipeline.report import time_steps
    from chainshear.pipeline.study import parse_study

    def steps(text):
        return time_steps(parse_study(tomllib.loads(text)))

    assert steps('[scene]\nn_particles = 128\n[scene.numerics]\ndt = 0.01\n[sweep]\nseed = [0, 1]') == "0.01"
    assert steps('[scene]\nn_particles = 128\n[sweep]\nrate = [0.01, 0.02, 0.05]\ndt = [0.01, 0.01, 0.005]\n'
                 'zip = [["rate", "dt"]]') == "0.005, 0.01"
    assert steps('[scene]\nn_particles = 128') == "0.005"
    assert steps('kind = "pulled_chain"\n[scene]\nlength = 10') == "0.05"
    assert time_steps(None) == "?"
