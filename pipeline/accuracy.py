"""What accuracy costs in time: the analysis and figures of studies/accuracy_*.toml.

Against the finest time step as the reference (same seed, so the same sample):
  * the decorrelation strain, where the two finest time steps first differ by more than 1% of
    the mean stress: beyond it chaos has turned integration error into a different trajectory;
  * the pointwise error of sigma(gamma) over the early window gamma <= gamma_d / 4, where
    trajectories are still deterministic, and the measured convergence order of the
    integrator there (fitted over the coarser steps, whose error is far above the reference's);
  * the error of what users report (peak stress, strain at the peak, plateau stress over
    2 <= gamma <= 3, f_perp at gamma = 1) set against the seed-to-seed spread of the same
    quantity: an error well below the spread costs nothing, one above it is a wrong answer;
  * the cost: wall time of every task, as recorded by the pipeline.
"""

import math

import numpy as np

from . import analysis as an
from .plotstyles import style, subplots


def metrics(ds):
    """Per (dt, seed): the user-facing numbers."""
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5)))
    out = {"peak": pk.value, "peak_strain": pk.at, "plateau": an.plateau(s, (2.0, 3.0))}
    if "f_perp" in ds:
        f = ds.f_perp.isel(chain=0)
        out["f_perp_1"] = f.sel({an.sample_dim(f): 1.0}, method="nearest")
    return out


def decorrelation_strain(ds, frac=0.01):
    s = ds.sigma_xy
    dts = np.sort(ds.dt.values)
    ref, nxt = s.sel(dt=dts[0]), s.sel(dt=dts[1])
    scale = float(np.abs(ref).mean())
    rms = np.sqrt(((nxt - ref) ** 2).mean("seed"))
    bad = np.flatnonzero(rms.values > frac * scale)
    return float(ref.strain.values[bad[0]]) if bad.size else float(ref.strain.values[-1])


def _window_errors(ds, g_w):
    """(dts coarsest first, errors (seed, dt)) of max |sigma_dt - sigma_ref| over strain <= g_w."""
    dts = np.sort(ds.dt.values)
    s = ds.sigma_xy.sel(strain=slice(0, g_w + 1e-12))
    ref = s.sel(dt=dts[0])
    err = np.abs(s - ref).max("strain")  # (dt, seed) or (seed, dt)
    coarse = dts[1:][::-1]
    return coarse, np.array([[float(err.sel(dt=d, seed=k)) for d in coarse] for k in ds.seed.values])


#: steps measured against the reference: at least this many times the finest, so that the
#: reference's own error is at most 1/8 of theirs at first order, 1/64 at second
FIT_FACTOR = 8
#: the most any local order (of any seed and rung) may differ from their median in a
#: deterministic window
ORDER_SPREAD = 0.75
#: windows shorter than this many steps of the coarsest fitted dt are not judged (their error is
#: that of a step or two, before any asymptotic rate has set in)
MIN_STEPS = 4


def _local_orders(dts, e):
    """Local convergence orders log(e_k / e_k+1) / log(dt_k / dt_k+1) along a coarse-to-fine ladder."""
    return np.log(e[..., :-1] / e[..., 1:]) / np.log(dts[:-1] / dts[1:])


def deterministic_window(ds):
    """The largest sample strain g_w such that, for every seed and every window [0, g] with
    g <= g_w, the errors against the finest dt along the ladder of steps >= FIT_FACTOR x the
    finest fall with dt at one consistent rate: every local order, of every seed and rung,
    within ORDER_SPREAD of their median (no order is presumed).  Windows of fewer than MIN_STEPS steps of
    the coarsest fitted dt are skipped.

    Past it some run meets a discrete event whose outcome depends on dt (a contact that just
    forms or opens within a step in one run and not in another, a small rearrangement): that
    seed's error then jumps to the size of the event, whatever dt, its local orders collapse,
    and an order fitted across it is meaningless (this is what made the earlier fit over
    gamma <= gamma_d / 4 report order 1).  0.0 if no window qualifies."""
    strains = [float(g) for g in np.sort(ds.strain.values) if g > 0]
    ref_dt = float(np.min(ds.dt.values))
    best = 0.0
    for g in strains:
        dts, e = _window_errors(ds, g)
        keep = dts >= FIT_FACTOR * ref_dt
        dts, e = dts[keep], e[:, keep]
        if "time" in ds.coords and dts.size:  # too few coarse steps in the window to judge it yet
            t = float(ds["time"].sel(dt=dts[0]).sel(strain=g, method="nearest").max())
            if t < MIN_STEPS * dts[0] * (1 - 1e-9):
                continue
        if dts.size < 3 or not np.all(e > 0):
            break
        p = _local_orders(dts, e)
        if not (np.all(np.isfinite(p)) and np.all(np.abs(p - np.median(p)) <= ORDER_SPREAD)):
            break
        best = g
    return best


def convergence(ds):
    """(window, dts, mean error per dt over seeds, fitted order) in :func:`deterministic_window`;
    the fit uses the steps >= FIT_FACTOR x the reference's."""
    g_w = deterministic_window(ds)
    if g_w <= 0:
        return g_w, np.array([]), np.array([]), np.nan
    dts, e = _window_errors(ds, g_w)
    mean = e.mean(axis=0)
    use = dts >= FIT_FACTOR * float(np.min(ds.dt.values))
    order = float(np.polyfit(np.log(dts[use]), np.log(mean[use]), 1)[0])
    return g_w, dts, mean, order


def table(ds):
    dts = np.sort(ds.dt.values)
    ref_dt = dts[0]
    g_d = decorrelation_strain(ds)
    g_w, _, _, order = convergence(ds)
    # the early-error column: the deterministic window, or (none) gamma_d / 4, labelled as such
    early = ds.sigma_xy.sel(strain=slice(0, (g_w if g_w > 0 else g_d / 4) + 1e-12))
    ref = early.sel(dt=ref_dt)
    m = metrics(ds)
    rows = []
    for dt in dts[::-1]:
        err = float(np.abs(early.sel(dt=dt) - ref).max("strain").mean("seed"))
        row = {"dt": float(dt), "wall": float(ds.wall_time.sel(dt=dt).mean("seed")), "early_error": err}
        for k, v in m.items():
            row[f"{k}_error"] = float(np.abs(v.sel(dt=dt) - v.sel(dt=ref_dt)).mean("seed"))
            row[f"{k}_spread"] = float(v.sel(dt=ref_dt).std("seed", ddof=1))
            row[k] = float(v.sel(dt=dt).mean("seed"))
        rows.append(row)
    return rows, g_d, order, g_w


def _pareto(points):
    pts = sorted(points)
    front, best = [], np.inf
    for t, e in pts:
        if e < best:
            front.append((t, e))
            best = e
    return front


def _table_beside(ds, spec, stem):
    """The accuracy plot's Markdown table, ``<store>/figures/<study>-table.md``."""
    path = f"{stem}-table.md"
    write_table(ds, path, spec.get("default_dt", 0.005))
    return [path]


@style("accuracy", ("default_dt",), side_output=_table_beside)
def accuracy(ds, spec, ax=None):
    rows, g_d, order, g_w = table(ds)
    default = spec.get("default_dt", 0.005)
    fig, axes = subplots(1, 3, figsize=(16, 4.3))
    early = (rf"max |Δσ| for γ ≤ {g_w:g} (deterministic window)" if g_w > 0 else
             rf"max |Δσ| for γ ≤ {g_d / 4:.3f} (no deterministic window)")
    for a, key, label in ((axes[0], "early_error", early),
                          (axes[1], "peak_error", "|Δ peak σ| (mean over seeds)")):
        pts = [(r["wall"], r[key]) for r in rows if r[key] > 0]
        a.loglog(*zip(*pts), "o", color="tab:blue")
        for r in rows:
            if r[key] > 0:
                a.annotate(f"dt={r['dt']:g}", (r["wall"], r[key]), fontsize=7, xytext=(4, 2), textcoords="offset points")
        front = _pareto(pts)
        a.loglog(*zip(*front), "-", color="tab:blue", alpha=0.5, label="Pareto front")
        d = [r for r in rows if np.isclose(r["dt"], default)]
        if d and d[0][key] > 0:
            a.loglog(d[0]["wall"], d[0][key], "*", ms=14, color="tab:red", label=f"default dt = {default:g}")
        if key == "peak_error":
            a.axhline(rows[-1]["peak_spread"], color="0.4", ls="--", label="seed-to-seed spread of the peak")
        a.set_xlabel("wall time per run [s] (one core)")
        a.set_ylabel(label)
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    _convergence_panel(axes[2], ds)
    fig.suptitle("What accuracy costs (N = 4096, L = W, rate 5e-2); " +
                 (f"measured order {order:.2f} for γ ≤ {g_w:g}" if g_w > 0 else
                  "no window where every dt is deterministic: measure the order on a smaller, shorter scene"))
    fig.tight_layout()
    return fig


def _convergence_panel(a, ds):
    """Error against dt, log-log, in the deterministic window, per seed and mean, with the fit."""
    g_w, dts, mean, order = convergence(ds)
    if g_w <= 0:
        a.text(0.5, 0.5, "no deterministic window", ha="center", transform=a.transAxes)
        return
    _, per_seed = _window_errors(ds, g_w)
    for k, e in zip(ds.seed.values, per_seed):
        a.loglog(dts, e, ".-", color="0.7", lw=0.8, label="each seed" if k == ds.seed.values[0] else None)
    a.loglog(dts, mean, "o", color="tab:blue", label="mean over seeds")
    use = dts >= FIT_FACTOR * float(np.min(ds.dt.values))
    c = np.polyfit(np.log(dts[use]), np.log(mean[use]), 1)
    a.loglog(dts, np.exp(np.polyval(c, np.log(dts))), "-", color="tab:blue", label=f"fit: slope {order:.2f}")
    a.loglog(dts, mean[0] * (dts / dts[0]) ** 2, ":", color="tab:red", label="slope 2")
    a.loglog(dts, mean[0] * (dts / dts[0]), ":", color="0.4", label="slope 1")
    a.set_xlabel("dt [time]")
    a.set_ylabel(rf"max |σ_dt − σ_ref| for γ ≤ {g_w:g}")
    a.set_title(f"convergence against dt = {float(np.min(ds.dt.values)):g}, deterministic window", fontsize=9)
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=7)


def write_table(ds, path, default=0.005):
    rows, g_d, order, g_w = table(ds)
    if g_w > 0:
        window = (f"Deterministic window (every local order of every seed's error against the finest dt within "
                  f"{ORDER_SPREAD} of their median, for every window up to it): γ ≤ {g_w:g}; measured convergence "
                  f"order there: {order:.2f}.")
        col = f"σ error, γ ≤ {g_w:g}"
    else:
        window = ("No window of at least 4 coarse steps where every dt is deterministic: some seed meets a "
                  "dt-dependent event (a contact forming or opening within a step in one run only) first, so no "
                  "order can be measured here; a smaller, shorter scene (fewer contacts to meet) can give one.")
        col = f"σ error, γ ≤ {g_d / 4:.3f} (not deterministic)"
    lines = [f"Reference: the finest dt ({rows[-1]['dt']:g}). Trajectories decorrelate at γ_d ≈ {g_d:.3f} "
             f"(the two finest steps differ by 1% of the stress). " + window, "",
             f"| dt | time per run [s] | {col} | peak σ error | plateau σ error | f⊥(γ=1) error | "
             "seed spread: peak / plateau / f⊥ |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        mark = " (default)" if np.isclose(r["dt"], default) else ""
        lines.append(f"| {r['dt']:g}{mark} | {r['wall']:.1f} | {r['early_error']:.2g} | {r['peak_error']:.2g} | "
                     f"{r['plateau_error']:.2g} | {r.get('f_perp_1_error', np.nan):.2g} | "
                     f"{r['peak_spread']:.2g} / {r['plateau_spread']:.2g} / {r.get('f_perp_1_spread', np.nan):.2g} |")
    text = "\n".join(lines) + "\n"
    from .store import write_text

    write_text(text, path)
    return text


def _convergence_table(ds, spec, stem):
    path = f"{stem}-convergence.md"
    g_w, dts, mean, order = convergence(ds)
    lines = [f"Deterministic window γ ≤ {g_w:g} (every local order within {ORDER_SPREAD} of their median); fitted order "
             f"{order:.2f} against dt = {float(np.min(ds.dt.values)):g}.", "", "| dt | max |Δσ| (mean over seeds) |",
             "|---|---|"] + [f"| {d:g} | {e:.3g} |" for d, e in zip(dts, mean)]
    from .store import write_text

    write_text("\n".join(lines) + "\n", path)
    return [path]


@style("convergence", side_output=_convergence_table)
def convergence_plot(ds, spec, ax=None):
    """The integrator's convergence order: error against dt, log-log, in the deterministic window
    (:func:`deterministic_window`), each seed and the mean, with the fitted slope."""
    fig, a = (subplots(figsize=(5.8, 4.4)) if ax is None else (ax.figure, ax))
    _convergence_panel(a, ds)
    if "title" in spec:
        fig.suptitle(spec["title"])
    fig.tight_layout()
    return fig


@style("skin")
def skin(ds, spec, ax=None):
    fig, axes = subplots(1, 2, figsize=(11, 4.2))
    s = ds.sigma_xy
    ref = s.sel(skin=1.0)
    for k in ds.skin.values:
        diff = np.abs(s.sel(skin=k) - ref).max("seed")
        axes[0].semilogy(s.strain, diff.values + 1e-17, label=f"skin {k:g}")
    axes[0].set_xlabel(r"$\gamma$")
    axes[0].set_ylabel(r"max over seeds |σ(skin) − σ(skin = 1)|")
    axes[0].legend(fontsize=8)
    axes[0].grid(alpha=0.3)
    w = ds.wall_time.mean("seed")
    axes[1].plot(ds.skin.values, w.values, "o-")
    axes[1].set_xlabel("skin [length]")
    axes[1].set_ylabel("wall time per run [s]")
    axes[1].grid(alpha=0.3)
    fig.suptitle("The skin changes the cost, not the result (differences start at round-off)")
    fig.tight_layout()
    return fig


@style("seed_spread")
def seed_spread(ds, spec, ax=None):
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5))).value
    pl = an.plateau(s, (2.0, 3.0))
    fig, axes = subplots(1, 3, figsize=(14, 4.2))
    Ns = ds.n_particles.values
    for N in Ns:
        for a, v, lab in ((axes[0], pk, "peak"), (axes[1], pl, "plateau")):
            x = v.sel(n_particles=N).values
            n = np.arange(2, x.size + 1)
            sem = [np.std(x[:k], ddof=1) / np.sqrt(k) for k in n]
            a.loglog(n, sem, "o-", label=f"N = {N}")
            a.set_xlabel("number of seeds")
            a.set_ylabel(f"standard error of the {lab} σ")
    for a in axes[:2]:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=8)
    w = ds.wall_time.mean("seed")
    axes[2].loglog(Ns, w.values, "o-")
    axes[2].set_xlabel("N")
    axes[2].set_ylabel("wall time per run [s]")
    axes[2].grid(alpha=0.3, which="both")
    fig.suptitle("What the sample-to-sample noise costs to beat")
    fig.tight_layout()
    return fig


def ways_to_pay(cost_ds, size_ds, errors=(0.10, 0.05, 0.02, 0.01), max_seeds=1000):
    """What a relative standard error of the peak stress costs in core time, paid three ways:

      * dt (one run per answer, N = 4096, the dt ladder ``cost_ds``): one run's error is at least
        the seed spread s at N = 4096, whatever dt; where s is small enough, the coarsest dt whose
        peak differs from the finest-dt run of the same seed by at most the error (mean over seeds);
      * seeds at N = 4096: n = ceil((s / error)^2) runs (at least 2), s the relative seed spread
        of the peak measured in the seed-spread study ``size_ds``;
      * size: the same at N = 1024 ... 65536 (L = W = sqrt(N) at every size, so each is the
        paper's L = W scene at another size; its own spread and time per run).
    Returns (header, rows) of a Markdown table; cells are "n x t = core-time".  The spreads come
    from 4 seeds per size, so the seed counts are estimates to about +-35 %."""
    m = metrics(cost_ds)["peak"]
    dts = sorted(float(d) for d in cost_ds.dt.values)
    ref = m.sel(dt=dts[0])
    mean_peak = float(ref.mean())
    dt_err = {d: float(abs(m.sel(dt=d) - ref).mean()) / mean_peak for d in dts[1:]}
    dt_time = {d: float(cost_ds.wall_time.sel(dt=d).mean()) for d in dts}
    pk = an.peak(size_ds.sigma_xy.sel(strain=slice(0, 2.5))).value
    sizes = [int(n) for n in size_ds.n_particles.values]
    spread = {n: float(pk.sel(n_particles=n).std("seed", ddof=1) / abs(pk.sel(n_particles=n).mean())) for n in sizes}
    t_run = {n: float(size_ds.wall_time.sel(n_particles=n).mean()) for n in sizes}
    header = (["relative error of the peak", "dt (1 run, N = 4096)"]
              + [f"seeds at N = {n} (spread {100 * spread[n]:.1f} %, peak {float(pk.sel(n_particles=n).mean()):.2f})"
                 for n in sizes])
    s4096 = spread.get(4096, min(spread.values()))
    rows = []
    for e in errors:
        ok = [d for d in dts[1:] if dt_err[d] <= e]
        if s4096 > e:
            cell = f"not reachable: one run's error is the seed spread, {100 * s4096:.1f} %, at every dt"
        elif ok:
            cell = f"dt = {max(ok):g}: {dt_time[max(ok)]:.0f} s"
        else:
            cell = f"not reachable (smallest dt error {100 * min(dt_err.values()):.1f} %)"
        row = [f"{100 * e:g} %", cell]
        costs = {}
        for n in sizes:
            k = max(2, math.ceil((spread[n] / e) ** 2))
            costs[n] = k * t_run[n]
            row.append(f"{k} x {t_run[n]:.1f} s = {_dur(costs[n])}" if k <= max_seeds else "> 1000 seeds")
        best = min(costs, key=costs.get)
        row[2 + sizes.index(best)] = f"**{row[2 + sizes.index(best)]}**"
        rows.append(row)
    return header, rows


def _dur(s):
    return f"{s / 3600:.1f} h" if s >= 3600 else (f"{s / 60:.1f} min" if s >= 60 else f"{s:.0f} s")
