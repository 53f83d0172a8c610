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
    rows, g_d, measured = accuracy.table(_ladder(order))
    assert measured == pytest.approx(order, abs=0.15)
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
    assert len(fig.axes) == 2 and fig.axes[0].get_xscale() == "log"
