"""Figures from study datasets.  A study declares them in ``[[plot]]`` tables; each style is a
function here, and the same functions take any dataset in a notebook.

Common keys: ``name`` (file name part), ``title``, ``sel`` (a table of dimension = value to
select first), ``xlim``, ``ylim``, ``logx``, ``logy``.
    style = "lines"       y vs the sample dimension (``x``), one line per ``hue`` value, the mean
                          over ``spread`` (e.g. seed) with a +-1 standard deviation band;
                          ``col`` makes one panel per value of another dimension.
    style = "peaks"       the peak of ``y`` (inside ``window`` of the sample coordinate) and where
                          it occurs, against the sweep dimension ``x``; mean +- sd over ``spread``
                          (for a study with an accuracy target on them: mean +- the achieved
                          standard error, with each point's number of seeds).
    style = "profile"     velocity profile |v_x| vs distance from the sliding plane at strain
                          ``at``, per ``hue``, with exponential fits (Fig. 3c).
    style = "snapshots"   particle configurations (monomers open, chains filled, velocity
                          arrows) at the snapshot strains of one task (Fig. 2); ``animate``
                          also writes a GIF of all frames.
    style = "beads"       pulled-chain configurations at several times (Fig. 3d); ``frame =
                          "driven"`` draws x relative to the driven bead (default "lab").
    style = "accuracy", "skin", "seed_spread"  the accuracy-cost figures (pipeline.accuracy).
Figures go to ``<store>/figures/<study>-<name>.png`` and ``.pdf``.
"""

import os

import numpy as np
import xarray as xr

from . import analysis as an
from .plotstyles import (CHOICES, COMMON_KEYS, KEYS, REQUIRED, SIDE_OUTPUTS, STYLES,  # noqa: F401
                         cmap_colors, style, subplots)
from .store import atomic_write, save_figure


def _label(da):
    """Axis label: the variable's declared symbol (or a short long_name, or its name) and units."""
    u = da.attrs.get("reduced_units", da.attrs.get("units", ""))
    ln = da.attrs.get("long_name", da.name)
    name = da.attrs.get("symbol") or (ln if len(str(ln)) < 30 else da.name)
    return f"{name} [{u}]" if u and u != "1" else str(name)


def _select(ds, sel):
    for d, v in (sel or {}).items():
        if d in ds.dims or d in ds.coords:
            ds = ds.sel({d: v})
    return ds


def _autoscale_y(a, lo, hi):
    """Fit the y range to the data inside the x range (zooms such as Fig. 1b, 1c)."""
    ys = []
    for ln in a.get_lines():
        x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
        ok = (x >= lo) & (x <= hi) & np.isfinite(y)
        ys.append(y[ok])
    ys = np.concatenate(ys) if ys else np.array([])
    if a.get_yscale() == "log":
        ys = ys[ys > 0]
        if ys.size:
            a.set_ylim(ys.min() / 1.3, ys.max() * 1.3)
    elif ys.size:
        pad = 0.05 * (ys.max() - ys.min() or 1.0)
        a.set_ylim(ys.min() - pad, ys.max() + pad)


def _finish(fig, ax, spec):
    for a in np.atleast_1d(ax):
        if spec.get("logx"):  # scales first: the y autoscale below must know a log axis
            a.set_xscale("log")
        if spec.get("logy"):
            a.set_yscale("log")
        if "xlim" in spec:
            a.set_xlim(*spec["xlim"])
            if "ylim" not in spec:
                _autoscale_y(a, *spec["xlim"])
        if "ylim" in spec:
            a.set_ylim(*spec["ylim"])
    if "title" in spec:
        fig.suptitle(spec["title"])
    fig.tight_layout()


@style("lines", ("y", "x", "hue", "spread", "col"))
def lines(ds, spec, ax=None):
    y = spec.get("y", "sigma_xy")
    da = ds[y]
    x = spec.get("x") or an.sample_dim(da)
    hue = spec.get("hue")
    spread = spec.get("spread")
    col = spec.get("col")
    cols = list(da[col].values) if col else [None]
    if ax is None:
        fig, axes = subplots(1, len(cols), figsize=(5.5 * len(cols), 4.2), squeeze=False)
        axes = axes[0]
    else:
        fig, axes = ax.figure, [ax]
    for a, cv in zip(axes, cols):
        sub = da.sel({col: cv}) if col else da
        hues = list(sub[hue].values) if hue else [None]
        colors = cmap_colors("viridis", np.linspace(0, 0.9, max(len(hues), 1)))
        for c, hv in zip(colors, hues):
            line = sub.sel({hue: hv}) if hue else sub
            if spread and spread in line.dims:
                mean = line.mean(spread)
                std = line.std(spread)
                n = int(line.count(spread).max())
            else:
                mean, std, n = line, None, 1
            dim = x if x in mean.dims else an.sample_dim(mean)
            extra = [d for d in mean.dims if d != dim]
            if extra:  # e.g. several chains: average them
                mean = mean.mean(extra)
                std = std.mean(extra) if std is not None else None
            xc = line[x]  # a coordinate along the sample dimension (e.g. signed strain of a cyclic run)
            xs = (xc.mean([d for d in xc.dims if d != dim]) if xc.ndim > 1 else xc).values
            a.plot(xs, mean.values, color=c, lw=1.4, label=(f"{hue} = {hv:g}" if isinstance(hv, (int, float, np.number))
                                                              else f"{hue} = {hv}") if hue else None)
            if std is not None and n > 1:
                a.fill_between(xs, (mean - std).values, (mean + std).values, color=c, alpha=0.2, lw=0)
        a.set_xlabel(_label(da[x]) if x in da.coords else x)
        a.set_ylabel(_label(da))
        if col:
            a.set_title(f"{col} = {cv}")
        if hue:
            a.legend(fontsize=8, title=(f"mean ± sd over {spread}" if spread else None), title_fontsize=7)
        a.grid(alpha=0.3)
    _finish(fig, axes, spec)
    return fig


@style("peaks", ("y", "x", "spread", "window"), required=("x",))
def peaks(ds, spec, ax=None):
    """Peak height (left panel) and where it occurs (right) of ``y`` against the sweep dimension
    ``x``; the peak is taken inside ``window = [lo, hi]`` of the sample coordinate; mean +- sd
    over ``spread``."""
    y = spec.get("y", "sigma_xy")
    da = ds[y]
    dim = an.sample_dim(da)
    if "window" in spec:
        da = da.sel({dim: slice(*spec["window"])})
    x = spec["x"]
    pk = an.peak(da, dim)
    spread = spec.get("spread")
    if ax is None:
        fig, axes = subplots(1, 2, figsize=(9.5, 3.8))
    else:
        fig, axes = ax.figure, [ax, ax.twinx()]
    xs = np.asarray(pk[x].values)
    targeted = _targeted(ds, y, spec.get("window"))
    for a, var, label in ((axes[0], "value", f"peak {_label(ds[y])}"), (axes[1], "at", f"at {_label(ds[y][dim])}")):
        v = pk[var]
        rest = [d for d in v.dims if d not in (x, spread)]
        if rest:
            v = v.mean(rest)
        name = f"{y}_peak" if var == "value" else f"{y}_peak_strain"
        if name in targeted and spread == "seed":  # an accuracy study: its achieved standard error
            m, sd = targeted[name]
            n = ds["n_seeds"].values
            for xi, mi, ni in zip(xs, m, n):
                a.annotate(f"{int(ni)}", (xi, mi), textcoords="offset points", xytext=(4, 4), fontsize=7)
        elif spread and spread in v.dims:
            m, sd = v.mean(spread).values, v.std(spread).values
        else:
            m, sd = v.values, np.zeros_like(v.values)
        a.errorbar(xs, m, yerr=sd, fmt="o-", ms=4, capsize=3, lw=1.2)
        a.set_xlabel(_label(ds[x]) if x in ds.coords else x)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    if targeted and spread == "seed":
        axes[0].set_title("mean ± standard error over seeds (accuracy target; seeds per point marked)", fontsize=8)
    elif spread:
        axes[0].set_title(f"mean ± sd over {spread}", fontsize=8)
    _finish(fig, axes, spec)
    if spec.get("logx") and np.issubdtype(xs.dtype, np.number):  # a few sweep values: label them plainly
        from matplotlib.ticker import NullLocator

        for a in axes:
            a.set_xticks(xs, [f"{v:g}" for v in xs])
            a.xaxis.set_minor_locator(NullLocator())
    return fig


def _targeted(ds, y, window):
    """{quantity name: (mean, error)} of an accuracy study's targets on ``y`` measured as this
    figure measures them (the same peak window), one value per sweep point of a 1-d sweep."""
    import json

    if "accuracy_targets" not in ds.attrs or "n_seeds" not in ds or ds["n_seeds"].ndim != 1:
        return {}
    out = {}
    for tg in json.loads(ds.attrs["accuracy_targets"])["targets"]:
        name = f"{tg['variable']}_{tg['quantity']}"
        if tg["variable"] == y and tg["quantity"] in ("peak", "peak_strain") and tg.get("window") == window:
            out[name] = (ds[name].values, ds[f"{name}_error"].values)
    return out


@style("profile", ("at", "box_y", "hue", "spread", "fit_range"))
def profile(ds, spec, ax=None):
    """|v_x| against the distance from the sliding plane, with exponential fits."""
    v = ds["v_x"]
    pdim = [d for d in v.dims if d.startswith("profile_")][0]
    v = v.sel({pdim: spec.get("at", float(v[pdim].values[0]))}, method="nearest")
    box_y = float(spec.get("box_y") or np.nanmax(ds["box_y"].values))
    hue = spec.get("hue")
    spread = spec.get("spread")
    fig, a = (subplots(figsize=(5.5, 4.2)) if ax is None else (ax.figure, ax))
    hues = list(v[hue].values) if hue else [None]
    colors = cmap_colors("plasma", np.linspace(0, 0.8, len(hues)))
    for c, hv in zip(colors, hues):
        sub = v.sel({hue: hv}) if hue else v
        prof = an.boundary_profile(sub, box_y)
        if spread and spread in prof.dims:
            prof = prof.mean(spread)
        d = prof["distance"].values
        a.plot(d, prof.values, "o", color=c, ms=4, label=f"{hue} = {hv}" if hue else "data")
        fit = an.decay_length(sub.mean(spread) if spread and spread in sub.dims else sub, box_y,
                              spec.get("fit_range"))
        xi, r2 = float(fit.decay_length), float(fit.r2)
        if np.isfinite(xi):
            ok = (d <= (spec.get("fit_range") or (0, box_y / 4))[1]) & (prof.values > 0)
            A = np.exp(np.mean(np.log(prof.values[ok]) + d[ok] / xi))
            dd = np.linspace(0, d.max(), 200)
            a.plot(dd, A * np.exp(-dd / xi), "-", color=c, lw=1, label=f"exp fit: ξ = {xi:.2f}, r² = {r2:.2f}")
    a.set_yscale("log")
    a.set_xlabel("distance from the sliding plane [length]")
    a.set_ylabel(r"$|v_x|$ [length / time]")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    _finish(fig, a, spec)
    return fig


def _draw_frame(a, p, k, dim, arrows=True):
    from matplotlib.collections import EllipseCollection

    x, y = p["x"].isel({dim: k}).values, p["y"].isel({dim: k}).values
    ok = np.isfinite(x)
    r = p["radius"].values[ok]
    chain = p["chain_id"].values[ok] >= 0
    x, y = x[ok], y[ok]
    a.add_collection(EllipseCollection(2 * r[~chain], 2 * r[~chain], 0, offsets=np.c_[x[~chain], y[~chain]],
                                       units="x", offset_transform=a.transData, facecolors="none",
                                       edgecolors="0.55", linewidths=0.4))
    a.add_collection(EllipseCollection(2 * r[chain], 2 * r[chain], 0, offsets=np.c_[x[chain], y[chain]], units="x",
                                       offset_transform=a.transData, facecolors="crimson", edgecolors="k",
                                       linewidths=0.4))
    if arrows and "vx" in p:
        vx, vy = p["vx"].isel({dim: k}).values[ok], p["vy"].isel({dim: k}).values[ok]
        step = max(1, x.size // 600)
        a.quiver(x[::step], y[::step], vx[::step], vy[::step], color="tab:blue", width=0.002, scale=None)
    Lx = float(np.nanmax(p["x"].values)) + 0.5
    a.set_xlim(0, Lx)
    a.set_ylim(0, Lx)
    a.set_aspect("equal")
    a.set_xticks([])
    a.set_yticks([])
    a.set_title(rf"$\gamma$ = {float(p[dim].values[k]):.3g}", fontsize=9)


@style("snapshots", ("at", "animate"))
def snapshots(ds, spec, ax=None, particles=None):
    p = particles
    if p is None:
        raise ValueError("snapshots need the study's per-particle file")
    dim = [d for d in p.dims if d.startswith("snapshot_")][0]
    coord = p[dim].values
    frames = ([int(np.argmin(np.abs(coord - a))) for a in spec["at"]] if "at" in spec else range(p.sizes[dim]))
    frames = list(frames)
    n = len(frames)
    fig, axes = subplots(1, n, figsize=(3.6 * n, 3.8), squeeze=False)
    for a, k in zip(axes[0], frames):
        _draw_frame(a, p, k, dim)
    _finish(fig, axes[0], spec)
    return fig


def animate(p, path, fps=8):
    from matplotlib.animation import FuncAnimation, PillowWriter

    dim = [d for d in p.dims if d.startswith("snapshot_")][0]
    fig, a = subplots(figsize=(5, 5))

    def draw(k):
        a.clear()
        _draw_frame(a, p, k, dim, arrows=False)

    anim = FuncAnimation(fig, draw, frames=p.sizes[dim])
    atomic_write(path, lambda tmp: anim.save(tmp, writer=PillowWriter(fps=fps)))
    return path


@style("beads", ("frame",), choices={"frame": ("lab", "driven")})
def beads(ds, spec, ax=None, particles=None):
    p = particles if particles is not None and "bead_x" in particles else ds
    dim = [d for d in p["bead_x"].dims if d != "bead"][0]
    fig, a = (subplots(figsize=(6, 4.2)) if ax is None else (ax.figure, ax))
    n = p.sizes[dim]
    colors = cmap_colors("winter", np.linspace(0, 1, n))
    frame = spec.get("frame", "lab")
    for k in range(n):
        x = p["bead_x"].isel({dim: k})
        if frame == "driven":
            x = x - x.isel(bead=0)
        a.plot(x, p["bead_y"].isel({dim: k}), "o-", ms=2.5, lw=0.8, color=colors[k],
               label=f"t = {float(p[dim].values[k]):.0f}")
    a.set_xlabel("x - x(driven bead) [length]" if frame == "driven" else "x [length]")
    a.set_ylabel("y [length]")
    a.legend(fontsize=7, ncol=2)
    a.grid(alpha=0.3)
    _finish(fig, a, spec)
    return fig


class FigureError(RuntimeError):
    """Figures of a study could not be drawn (its data are kept; ``chainshear plot`` redraws)."""

    def __init__(self, study, failures, written):
        self.failures = failures
        self.written = written
        lines = [f"figure {k} ({style_}) of {study}: {msg}" for k, style_, msg in failures]
        super().__init__("; ".join(lines) + ". The data are saved; fix the [[plot]] table and run "
                         "'chainshear plot' on the study to redraw")


def plot_study(study, store_root, log=print):
    """Draw every ``[[plot]]`` of ``study`` from ``<store>/<study>.nc``; returns file paths.
    Raises :class:`FigureError` (after drawing all the others) if any figure failed."""
    return draw_study(study, *load_study_data(study, store_root), store_root)


def load_study_data(study, store_root):
    """(dataset, per-particle dataset or None) of a study, read into memory from the store."""
    path = os.path.join(store_root, f"{study.name}.nc")
    ppath = os.path.join(store_root, f"{study.name}_particles.nc")
    with xr.open_dataset(path) as ds:
        ds = ds.load()
    particles = None
    if os.path.exists(ppath):
        with xr.open_dataset(ppath) as p:
            particles = p.load()
    return ds, particles


def draw_study(study, ds, particles, store_root):
    """Draw every ``[[plot]]`` of ``study`` from its datasets in memory into
    ``<store>/figures``: no netCDF access (HDF5 is not thread-safe), so ``chainshear run`` may
    call it from a background thread.  Returns file paths; raises :class:`FigureError`."""
    out_dir = os.path.join(store_root, "figures")
    os.makedirs(out_dir, exist_ok=True)
    written = []
    failures = []
    for k, spec in enumerate(study.plots):
        try:
            written.extend(_one_plot(study, k, spec, ds, particles, out_dir))
        except Exception as err:  # one figure that cannot be drawn must not stop the others
            failures.append((k, spec.get("style", "lines"), f"{type(err).__name__}: {err}"))
    if failures:
        raise FigureError(study.name, failures, written)
    return written


def _one_plot(study, k, spec, ds, particles, out_dir):
    """Draw plot number ``k`` of a study; returns the files written."""
    written = []
    fn = STYLES[spec.get("style", "lines")]
    sub = _select(ds, spec.get("sel"))
    psub = _select(particles, spec.get("sel")) if particles is not None else None
    if psub is not None:
        for d in [d for d, _ in study.dims if d in psub.dims]:
            psub = psub.isel({d: 0})  # one task's particles
    kwargs = {"particles": psub} if fn in (snapshots, beads) else {}
    fig = fn(sub, spec, **kwargs)
    stem = os.path.join(out_dir, f"{study.name}-{spec.get('name', spec.get('style', 'lines') + str(k))}")
    for ext in ("png", "pdf"):
        save_figure(fig, f"{stem}.{ext}", dpi=130)
    written.append(f"{stem}.png")
    if spec.get("animate") and psub is not None:
        written.append(animate(psub, f"{stem}.gif"))
    side = SIDE_OUTPUTS.get(spec.get("style", "lines"))
    if side is not None:
        written.extend(side(sub, spec, os.path.join(out_dir, study.name)))
    return written


from . import accuracy  # noqa: E402,F401  (its plot styles register themselves)
