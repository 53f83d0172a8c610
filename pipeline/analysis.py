"""Analysis on study datasets, in the words of the physics.  Every function takes xarray
objects (any extra dimensions -- chain length, seed, rate -- are carried through) and returns
xarray objects, so the same calls work in a notebook on any chainshear dataset.

    import xarray as xr
    from chainshear.pipeline import analysis as an
    ds = xr.open_dataset("results/demo.nc")
    peak = an.peak(ds.sigma_xy)                      # .value and .at (its strain), per chain_length, seed
    an.plateau(ds.sigma_xy, window=(3.0, 4.0))
"""

import numpy as np
import xarray as xr


def sample_dim(da):
    for d in ("strain", "strain_path", "pull_time"):
        if d in da.dims:
            return d
    for d in da.dims:  # an observable on its own cadence: "<observable>_strain", "profile_time", ...
        if d.endswith(("_strain", "_strain_path", "_time")):
            return d
    raise ValueError(f"no sample dimension (strain, strain_path or pull_time) in {da.dims}")


def peak(da, dim=None):
    """Dataset with ``value`` (the maximum along ``dim``) and ``at`` (where it is)."""
    dim = dim or sample_dim(da)
    filled = da.fillna(-np.inf)
    idx = filled.argmax(dim)
    value = da.isel({dim: idx})
    at = da[dim].isel({dim: idx})
    bad = da.isnull().all(dim)
    return xr.Dataset({"value": value.where(~bad).drop_vars(dim, errors="ignore"),
                       "at": at.where(~bad).drop_vars(dim, errors="ignore")})


def plateau(da, window, dim=None):
    """Mean of ``da`` over ``window = (start, stop)`` of the sample coordinate."""
    dim = dim or sample_dim(da)
    return da.sel({dim: slice(*window)}).mean(dim)


def overshoot_ratio(da, window, dim=None):
    """Peak over late-window plateau: > 1 for a stress overshoot."""
    return peak(da, dim)["value"] / plateau(da, window, dim)


def rise_exponent(da, window, dim=None):
    """Exponent a of sigma ~ gamma^a fitted in log-log over ``window`` of the initial rise
    (the paper fits a = 2 for L = 2W).  Values <= 0 in the window are ignored."""
    dim = dim or sample_dim(da)
    sub = da.sel({dim: slice(*window)})
    x = np.log(sub[dim].values)

    def fit(y):
        ok = np.isfinite(y) & (y > 0)
        if ok.sum() < 3:
            return np.nan
        return np.polyfit(x[ok], np.log(y[ok]), 1)[0]

    return xr.apply_ufunc(fit, sub, input_core_dims=[[dim]], vectorize=True)


def first_crossing(da, level, dim=None, downward=True):
    """The sample coordinate where ``da`` first crosses ``level`` (e.g. f_perp = 1/2)."""
    dim = dim or sample_dim(da)
    coord = da[dim].values

    def cross(y):
        below = (y < level) if downward else (y > level)
        idx = np.flatnonzero(below & np.isfinite(y))
        if idx.size == 0:
            return np.nan
        k = idx[0]
        if k == 0:
            return coord[0]
        y0, y1 = y[k - 1], y[k]
        return coord[k - 1] + (level - y0) * (coord[k] - coord[k - 1]) / (y1 - y0)

    return xr.apply_ufunc(cross, da, input_core_dims=[[dim]], vectorize=True)


def boundary_profile(v_x, box_y, n_bins=None):
    """Fold a velocity profile about the sliding plane: distance from the plane and the speed
    magnitude, averaged over the two sides (top slabs move forward, bottom slabs backward)."""
    y = v_x["y"].values
    d = np.minimum(y, box_y - y)
    sign = np.where(y > box_y / 2, 1.0, -1.0)
    signed = v_x * xr.DataArray(sign, dims="y")
    signed = signed.assign_coords(distance=("y", d))
    return signed.groupby("distance").mean()


def decay_length(v_x, box_y, fit_range=None):
    """Exponential decay length xi of the folded profile |v|(d) ~ A exp(-d / xi) near the
    sliding plane (Fig. 3c); also returns the fit's r^2 (how exponential the profile is)."""
    prof = boundary_profile(v_x, box_y)
    d = prof["distance"].values
    lo, hi = fit_range or (0.0, box_y / 4)

    def fit(v):
        ok = (d >= lo) & (d <= hi) & np.isfinite(v) & (v > 0)
        if ok.sum() < 3:
            return np.array([np.nan, np.nan])
        slope, icpt = np.polyfit(d[ok], np.log(v[ok]), 1)
        pred = slope * d[ok] + icpt
        resid = np.log(v[ok]) - pred
        r2 = 1 - resid.var() / np.log(v[ok]).var() if np.log(v[ok]).var() > 0 else np.nan
        return np.array([-1.0 / slope if slope < 0 else np.inf, r2])

    out = xr.apply_ufunc(fit, prof, input_core_dims=[["distance"]], output_core_dims=[["fit"]], vectorize=True)
    return xr.Dataset({"decay_length": out.isel(fit=0), "r2": out.isel(fit=1)})


def band_distance(chain_y, box_y):
    """Distance of a chain's centre of mass from the sliding plane (where the band forms)."""
    return np.minimum(chain_y, box_y - chain_y)


def seed_spread(da, dim="seed"):
    """(mean, standard deviation, standard error) over samples."""
    n = da.count(dim)
    std = da.std(dim, ddof=1)
    return xr.Dataset({"mean": da.mean(dim), "std": std, "sem": std / np.sqrt(n)})
