"""Figures from datasets: the plotted numbers are the data's (bad plot tables: test_study.py)."""

import matplotlib

matplotlib.use("Agg")
import numpy as np
import xarray as xr

from chainshear.pipeline.plots import peaks


def _synthetic():
    strain = np.linspace(0, 3, 301)
    theta = np.array([0.0, 45.0, 90.0])
    seed = np.array([0, 1])
    centre = 0.5 + theta / 90.0
    height = np.array([[2.0, 2.2], [5.0, 5.4], [4.0, 4.1]])
    s = height[:, :, None] * np.exp(-((strain[None, None, :] - centre[:, None, None]) / 0.2) ** 2)
    ds = xr.Dataset({"sigma_xy": (("orientation", "seed", "strain"), s, {"units": "force / length"})},
                    coords={"orientation": theta, "seed": seed, "strain": strain})
    return ds, height, centre


def test_peaks_plot_shows_the_mean_peak_and_its_strain():
    ds, height, centre = _synthetic()
    fig = peaks(ds, {"x": "orientation", "spread": "seed", "window": [0.0, 2.5]})
    left, right = fig.axes[0].lines[0], fig.axes[1].lines[0]
    np.testing.assert_allclose(left.get_xdata(), [0, 45, 90])
    np.testing.assert_allclose(left.get_ydata(), height.mean(axis=1), rtol=1e-3)
    np.testing.assert_allclose(right.get_ydata(), centre, atol=0.011)


def test_log_axes_with_an_x_range_get_a_positive_y_range():
    from chainshear.pipeline.plots import lines

    ds, _, _ = _synthetic()
    ds["sigma_xy"] = 4 * ds.sigma_xy + 0.1  # positive, but a linear 5% pad would reach below zero
    fig = lines(ds.isel(orientation=1), {"y": "sigma_xy", "spread": "seed", "logx": True, "logy": True,
                                         "xlim": [0.1, 1.0]})
    a = fig.axes[0]
    lo, hi = a.get_ylim()
    assert a.get_yscale() == "log" and 0 < lo < hi


def test_an_animation_is_written_whole_as_every_figure_is(tmp_path, monkeypatch):
    """``plots.animate`` (a study's ``animate = true``) writes its GIF through the store's atomic
    write: a GIF under its name, no temporary file beside it, and an encoder failing halfway
    through its file keeps the GIF before it whole."""
    import os

    import pytest

    from chainshear.pipeline import plots

    rng = np.random.default_rng(0)
    snap = np.array([0.0, 0.5, 1.0])
    p = xr.Dataset({"x": (("snapshot_strain", "particle"), rng.uniform(0, 8, (3, 12))),
                    "y": (("snapshot_strain", "particle"), rng.uniform(0, 8, (3, 12))),
                    "radius": ("particle", np.full(12, 0.5)),
                    "chain_id": ("particle", np.r_[np.zeros(3, dtype=int), np.full(9, -1)])},
                   coords={"snapshot_strain": snap})
    path = str(tmp_path / "film.gif")
    assert plots.animate(p, path) == path
    before = open(path, "rb").read()
    assert before[:4] == b"GIF8" and not [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")]

    def broken(writer):  # the encoder fails halfway through the file it writes
        with open(writer.outfile, "wb") as fh:
            fh.write(b"GIF89a, half of it")
        raise RuntimeError("the encoder failed")

    from matplotlib.animation import PillowWriter

    monkeypatch.setattr(PillowWriter, "finish", broken)
    with pytest.raises(RuntimeError):
        plots.animate(p, path)
    assert open(path, "rb").read() == before and not [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")]
