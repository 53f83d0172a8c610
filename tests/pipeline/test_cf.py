"""Datasets other tools accept: the IOOS CF compliance checker (suite cf:1.8) finds no error in
any dataset the pipeline writes -- assembled, per-particle and per-task -- for steady and cyclic
shear and the pulled chain, with every observable on."""

import glob
import json
import os

import pytest

from chainshear.pipeline.cli import main
from tests import references
from tests.pipeline.conftest import write_study

checker = references.module("compliance_checker.runner", "the IOOS CF compliance checker",
                            'pip install compliance-checker (in the test extra)')

STEADY = """
name = "cf_steady"
description = "CF check: steady shear with every observable"
[scene]
n_particles = 128
[scene.chains]
length = 8
break_strain = 0.5
[scene.protocol]
rate = 0.2
strain = 0.2
[scene.observables]
sigma_xy = { every = 0.02 }
pressure = { every = 0.05 }
energy = { every = 0.05 }
velocity_profile = { every = 0.1, bins = 8 }
f_perp = { every = 0.02 }
chain_com = { every = 0.05 }
snapshot = { at = [0.0, 0.2] }
broken_bonds = { every = 0.05 }
[sweep]
seed = [0, 1]
chain_stiffness = [5.0, 10.0]
"""
CYCLIC = """
name = "cf_cyclic"
[scene]
n_particles = 128
[scene.protocol]
kind = "cyclic"
rate = 0.2
amplitude = 0.1
cycles = 1
[scene.observables]
sigma_xy = { every = 0.02 }
velocity_profile = { every = 0.1, bins = 8 }
snapshot = { at = [0.2] }
[sweep]
cases = [{seed = 0, rate = 0.2}, {seed = 1, rate = 0.1}]
"""
PULLED = """
name = "cf_pulled"
kind = "pulled_chain"
[scene]
length = 10
duration = 100.0
[scene.observables]
force = { every = 2.0 }
configuration = { every = 50.0 }
[sweep]
chain_stiffness = [0.1, 0.3]
drag_law = ["projected", "horizontal"]
"""


def _errors(path, tmp_path):
    checker.CheckSuite.load_all_available_checkers()
    out = str(tmp_path / (os.path.basename(path) + ".json"))
    checker.ComplianceChecker.run_checker(path, ["cf:1.8"], 0, "normal", output_filename=out, output_format="json")
    with open(out) as fh:
        report = json.load(fh)["cf:1.8"]
    return [m for p in report["high_priorities"] for m in p["msgs"]]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cf")
    paths = [write_study(tmp, text, name) for name, text in (("s", STEADY), ("c", CYCLIC), ("p", PULLED))]
    out = str(tmp / "store")
    assert main(["run", *paths, "--out", out, "--scheduler", "sync", "--quiet"]) == 0
    return out


def test_every_dataset_the_pipeline_writes_passes_the_cf_checker(store, tmp_path):
    files = [os.path.join(store, f) for f in ("cf_steady.nc", "cf_steady_particles.nc", "cf_cyclic.nc",
                                               "cf_cyclic_particles.nc", "cf_pulled.nc")]
    tasks = glob.glob(os.path.join(store, "tasks", "*.nc"))
    assert len(tasks) == 2 * 4 + 2 * 2 + 4  # steady and cyclic, each with its particle file; pulled
    for f in files + tasks:
        assert _errors(f, tmp_path) == [], f


def test_no_dimension_is_cf_calendar_time(store):
    """The pulled chain's reduced time is ``pull_time``: a dimension named ``time`` would be taken
    for calendar time by CF readers (see pipeline/cf.py)."""
    import xarray as xr

    with xr.open_dataset(os.path.join(store, "cf_pulled.nc")) as ds:
        assert "time" not in ds.dims and "pull_time" in ds.F_tot.dims
        assert ds.pull_time.attrs["reduced_units"] == "time" and ds.pull_time.attrs["units"] == "1"
        assert float(ds.pull_time[-1]) == pytest.approx(100.0)


def test_reduced_units_stay_machine_readable(store):
    import xarray as xr

    with xr.open_dataset(os.path.join(store, "cf_steady.nc")) as ds:
        assert ds.sigma_xy.attrs["units"] == "1" and ds.sigma_xy.attrs["reduced_units"] == "force / length"
        assert ds.wall_time.attrs["units"] == "s" and "reduced units" in ds.attrs["unit_system"]
        assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["history"] and ds.attrs["title"]
        assert "_FillValue" not in ds.strain.encoding or ds.strain.encoding["_FillValue"] is None
        assert ds.seed.dtype.itemsize <= 8


def test_the_checker_flags_what_the_pipeline_avoids(store, tmp_path):
    """Positive controls: the same checker, the same rule set, finds errors in files broken the
    ways pipeline/cf.py guards against -- a variable in reduced units written with its reduced
    unit as ``units`` (not UDUNITS), and a dimension ``time`` with units that are not calendar
    time -- so the empty error lists above mean something."""
    import xarray as xr

    with xr.open_dataset(os.path.join(store, "cf_steady.nc")) as ds:
        bad = ds.load()
    bad.sigma_xy.attrs["units"] = "force / length"           # not a UDUNITS unit
    path = str(tmp_path / "bad_units.nc")
    bad.to_netcdf(path)
    errors = _errors(path, tmp_path)
    assert any("sigma_xy" in m and "units" in m for m in errors), errors
    with xr.open_dataset(os.path.join(store, "cf_pulled.nc")) as ds:
        pulled = ds.load()
    renamed = pulled.rename({"pull_time": "time"})
    renamed["time"].attrs["units"] = "time"                   # a dimension `time` that is not calendar time
    path = str(tmp_path / "bad_time.nc")
    renamed.to_netcdf(path)
    assert any("time" in m for m in _errors(path, tmp_path))


def test_to_cf_appends_history_and_guards_the_32_bit_integers():
    """Unit checks of pipeline/cf.py that the datasets above never exercise (mutation testing
    found them unguarded): a history line is appended to an existing history, on a new line; a
    64-bit integer variable is written as int32 when it fits, from 2**30 to 2**31 - 1 included,
    and refused beyond; the caller's dataset keeps its own attributes."""
    import numpy as np
    import xarray as xr

    from chainshear.pipeline.cf import to_cf

    ds = xr.Dataset({"n": ("k", np.array([1, 2**30, 2**31 - 1], dtype=np.int64))},
                    attrs={"history": "2026-01-01T00:00:00Z: made by hand"})
    ds.n.attrs["units"] = "length"
    out, enc = to_cf(ds, history="checked")
    first, second = out.attrs["history"].split("\n")
    assert first == "2026-01-01T00:00:00Z: made by hand" and second.endswith(": checked")
    assert enc["n"]["dtype"] == "int32"
    assert enc["n"]["zlib"] is True and enc["n"]["complevel"] == 1   # data variables compressed, lightly
    assert out.attrs["title"] == "chainshear dataset" and out.attrs["Conventions"] == "CF-1.8"
    assert out.n.attrs == {"units": "1", "reduced_units": "length"} and ds.n.attrs == {"units": "length"}
    assert ds.attrs["history"] == "2026-01-01T00:00:00Z: made by hand"
    fresh, _ = to_cf(xr.Dataset(), history="new")
    assert fresh.attrs["history"].endswith(": new") and "\n" not in fresh.attrs["history"]
    for big in (2**31, 2**31 + 5, -(2**31) - 1, 3**31):
        with pytest.raises(ValueError, match="32-bit"):
            to_cf(xr.Dataset({"n": ("k", np.array([0, big], dtype=np.int64))}))
