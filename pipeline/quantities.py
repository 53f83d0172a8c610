"""The quantities a study can ask about: one number per task, measured from a recorded variable
with the functions of :mod:`pipeline.analysis`.

Accuracy targets (:mod:`pipeline.adaptive`) and claims (:mod:`pipeline.claims`) name a
quantity, a variable and the quantity's parameters; :func:`measure` computes it on a task's
dataset or on a whole study's dataset (the sweep dimensions are carried through).  Before the
quantity is taken, dimensions of the variable that are neither the sample dimension nor a sweep
dimension (one value per chain, say) are averaged over, as the figures do.

    quantity        parameters            what it is                                  units
    peak            window (optional)     the maximum of the variable (inside window) the variable's
    peak_strain     window (optional)     where that maximum is                       the sample's
    plateau         window                the mean over window                        the variable's
    crossing        level                 where it first falls below level            the sample's
    crossing_up     level                 where it first rises above level            the sample's
    value_at        at                    the sample nearest to at                    the variable's
    final           (none)                the last sample with a value                the variable's
    rise_exponent   window                a in variable ~ sample^a fitted over window 1
    decay_length    at, window            the decay length of a velocity profile      length
                                          (profile at sample at, fit over window of
                                          the distance from the sliding plane)
    decay_r2        at, window            the r^2 of that fit (1: exponential)        1
    fraction_near   at, distance          the fraction of chain beads within distance 1
                                          of the sliding plane at snapshot at
                                          (a per-particle snapshot variable: y)

A value that does not exist (a level never crossed, a window with no sample) is NaN.
"""

import dataclasses

import numpy as np
import xarray as xr

from . import analysis as an


@dataclasses.dataclass(frozen=True)
class Quantity:
    name: str
    needs: tuple            # parameters it requires
    optional: tuple         # parameters it may take
    units: str              # "variable", "sample", or a unit string
    long_name: str          # pattern with {} for the variable
    layout: str = "scalar"  # the layout of the variable it reads: scalar, profile or per_particle


QUANTITIES = {q.name: q for q in (
    Quantity("peak", (), ("window",), "variable", "peak of {}"),
    Quantity("peak_strain", (), ("window",), "sample", "where the peak of {} is"),
    Quantity("plateau", ("window",), (), "variable", "plateau of {}"),
    Quantity("crossing", ("level",), (), "sample", "first crossing of {} below the level"),
    Quantity("crossing_up", ("level",), (), "sample", "first crossing of {} above the level"),
    Quantity("value_at", ("at",), (), "variable", "{} at a sample"),
    Quantity("final", (), (), "variable", "last value of {}"),
    Quantity("rise_exponent", ("window",), (), "1", "exponent of the rise of {}"),
    Quantity("decay_length", ("at", "window"), (), "length", "decay length of the profile {}", "profile"),
    Quantity("decay_r2", ("at", "window"), (), "1", "r^2 of the exponential fit of the profile {}", "profile"),
    Quantity("fraction_near", ("at", "distance"), (), "1", "fraction of chain beads near the sliding plane",
             "per_particle"),
)}
#: every parameter some quantity takes: what a target or claim table may hold beside the quantity
PARAMETERS = ("window", "level", "at", "distance")


def _reduce_extra(da, keep, dim):
    rest = [d for d in da.dims if d != dim and d not in keep]
    return da.mean(rest) if rest else da


def _nearest(da, dim, at):
    return da.sel({dim: at}, method="nearest")


def measure(ds, quantity, variable, params, keep=()):
    """``quantity`` of ``ds[variable]`` with ``params`` ({window, level, at, distance});
    ``keep``: the dimensions to carry through (a study's sweep dimensions).  ``ds`` is a task's
    or a study's dataset (the per-particle one for ``fraction_near``).  Returns a DataArray over
    the kept dimensions (a 0-d one for a task)."""
    q = QUANTITIES[quantity]
    if q.layout == "per_particle":
        return _fraction_near(ds, params, keep)
    if q.layout == "profile":
        return _profile_fit(ds, variable, params, keep, quantity)
    da = ds[variable]
    dim = an.sample_dim(da)
    da = _reduce_extra(da, keep, dim)
    window = params.get("window")
    if quantity in ("peak", "peak_strain"):
        if window is not None:
            da = da.sel({dim: slice(*window)})
        p = an.peak(da, dim)
        return p["value"] if quantity == "peak" else p["at"]
    if quantity == "plateau":
        return an.plateau(da, window, dim)
    if quantity in ("crossing", "crossing_up"):
        return an.first_crossing(da, params["level"], dim, downward=quantity == "crossing")
    if quantity == "value_at":
        return _nearest(da, dim, params["at"]).drop_vars(dim)
    if quantity == "final":
        return xr.apply_ufunc(_last_finite, da, input_core_dims=[[dim]], vectorize=True)
    if quantity == "rise_exponent":
        return an.rise_exponent(da, window, dim)
    raise KeyError(quantity)


def _last_finite(y):
    ok = np.flatnonzero(np.isfinite(y))
    return y[ok[-1]] if ok.size else np.nan


def _profile_fit(ds, variable, params, keep, quantity):
    da = ds[variable]
    sample = [d for d in da.dims if d != "y" and d.endswith(("_strain", "_time", "strain"))]
    if sample:
        da = _nearest(da, sample[0], params["at"]).drop_vars(sample[0])
    da = _reduce_extra(da, keep, "y")
    box_y = float(np.nanmax(ds["box_y"].values)) if "box_y" in ds else float(ds.attrs["box_y"])
    fit = an.decay_length(da, box_y, tuple(params["window"]))
    return fit["decay_length"] if quantity == "decay_length" else fit["r2"]


def _fraction_near(ds, params, keep):
    dim = next(d for d in ds["y"].dims if d.startswith("snapshot_"))
    y = _nearest(ds["y"], dim, params["at"]).drop_vars(dim)
    chain = ds["chain_id"]
    if dim in chain.dims:
        chain = _nearest(chain, dim, params["at"]).drop_vars(dim)
    box_y = ds["box_y"] if "box_y" in ds else float(ds.attrs["box_y"])
    d = np.minimum(y, box_y - y)
    beads = chain >= 0
    near = (d < params["distance"]).where(beads)
    return near.sum("particle") / beads.sum("particle")


def units_of(quantity, variable_units, sample_units):
    """The units of a quantity of a variable with ``variable_units`` sampled in ``sample_units``."""
    u = QUANTITIES[quantity].units
    return variable_units if u == "variable" else sample_units if u == "sample" else u
