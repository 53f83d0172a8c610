"""Figures from datasets: the plotted numbers are the data's, and bad plot tables are refused."""

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pytest
import xarray as xr

from pipeline import load_study
from pipeline.plots import peaks
from pipeline.study import StudyError
from tests.pipeline.conftest import write_study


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


def test_peaks_plot_needs_a_sweep_dimension(tmp_path):
    path = write_study(tmp_path, """
        [scene]
        n_particles = 128
        [sweep]
        seed = [0, 1]
        [[plot]]
        kind = "peaks"
        y = "sigma_xy"
        """)
    with pytest.raises(StudyError) as err:
        load_study(path)
    assert "plot[0].x" in str(err.value)
    path = write_study(tmp_path, """
        [scene]
        n_particles = 128
        [sweep]
        seed = [0, 1]
        [[plot]]
        kind = "peaks"
        x = "rate"
        """, "t2")
    with pytest.raises(StudyError) as err:
        load_study(path)
    assert "plot[0].x" in str(err.value) and "seed" in str(err.value)
