"""The accuracy-cost analysis: it measures the order it is given, and writes its table."""

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pytest
import xarray as xr

from chainshear.pipeline import accuracy
from chainshear.pipeline.plots import SIDE_OUTPUTS


def _ladder(order, C=0.5):
    dt = np.array([0.016, 0.008, 0.004, 0.002, 0.001, 0.0005])
    seed = np.arange(3)
    strain = np.linspace(0, 3, 301)
    base = 2 + np.sin(3 * strain)[None, :] + 0.1 * seed[:, None]
    sig = base[None] + C * dt[:, None, None] ** order * (1 + strain)[None, None, :]
    wall = np.broadcast_to((1e-3 / dt)[:, None], (dt.size, seed.size)).copy()
    return xr.Dataset({"sigma_xy": (("dt", "seed", "strain"), sig), "wall_time": (("dt", "seed"), wall)},
                      coords={"dt": dt, "seed": seed, "strain": strain})


@pytest.mark.parametrize("order", [1, 2])
def test_measured_order_is_the_order_of_the_error(order):
    rows, g_d, measured, window = accuracy.table(_ladder(order))
    assert measured == pytest.approx(order, abs=0.15) and window == 3.0
    assert [r["dt"] for r in rows] == sorted(r["dt"] for r in rows)[::-1]  # coarsest first
    assert rows[0]["wall"] < rows[-1]["wall"]


def test_accuracy_plot_writes_its_table_beside_the_figure(tmp_path):
    ds = _ladder(2)
    stem = str(tmp_path / "study")
    paths = SIDE_OUTPUTS["accuracy"](ds, {"default_dt": 0.004}, stem)
    assert paths == [f"{stem}-table.md"]
    text = open(paths[0]).read()
    assert "| dt |" in text and "0.016" in text
    fig = accuracy.accuracy(ds, {"default_dt": 0.004})
    assert len(fig.axes) == 3 and fig.axes[0].get_xscale() == "log"


def test_the_deterministic_window_ends_where_a_seed_meets_an_event():
    """An event (a jump whose size does not depend on dt, in one seed, from strain 1.5 on, at
    every step but the reference) ends the window there; the order fitted inside it is the
    integrator's, where a fit across it would not be."""
    ds = _ladder(2)
    jump = xr.where((ds.seed == 1) & (ds.strain >= 1.5) & (ds.dt > ds.dt.min()), 1e-3, 0.0)
    ds["sigma_xy"] = ds.sigma_xy + jump
    g_w, dts, mean, order = accuracy.convergence(ds)
    assert 1.4 < g_w < 1.5 and order == pytest.approx(2.0, abs=0.1)
    whole = accuracy._window_errors(ds, 3.0)[1].mean(axis=0)
    assert abs(np.polyfit(np.log(dts[:3]), np.log(whole[:3]), 1)[0] - 2.0) > 0.3  # what a fit across it gives


def test_convergence_plot_and_its_table(tmp_path):
    ds = _ladder(1)
    paths = SIDE_OUTPUTS["convergence"](ds, {}, str(tmp_path / "s"))
    text = open(paths[0]).read()
    assert "fitted order 1.0" in text or "fitted order 0.9" in text
    fig = accuracy.convergence_plot(ds, {"title": "t"})
    assert fig.axes[0].get_xscale() == "log"
