"""The report reads the studies stored in datasets, including those of earlier versions."""

import xarray as xr

from chainshear.pipeline.report import _stored_study

OLD = """name = "old"
[scene]
n_particles = 128
[scene.protocol]
strain = 0.1
[[plot]]
kind = "lines"
y = "sigma_xy"
"""


def test_a_study_text_from_before_plot_styles_still_reads():
    """Datasets written before a figure's ``kind`` became its ``style`` keep their study text
    as written; the report reads it with the old key taken as the style (a new study file with
    ``kind`` is refused instead: tests/pipeline/test_study.py)."""
    ds = xr.Dataset(attrs={"study_text": OLD, "study_name": "old"})
    st = _stored_study(ds, "old")
    assert st.name == "old" and st.plots[0]["style"] == "lines" and "kind" not in st.plots[0]
