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

import matplotlib.pyplot as plt
import numpy as np

from . import analysis as an
from .plotkinds import kind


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


def table(ds):
    dts = np.sort(ds.dt.values)
    ref_dt = dts[0]
    g_d = decorrelation_strain(ds)
    early = ds.sigma_xy.sel(strain=slice(0, g_d / 4))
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
    coarse = [r for r in rows if r["dt"] >= 4 * ref_dt and r["early_error"] > 0]
    order = np.nan
    if len(coarse) >= 3:
        x = np.log([r["dt"] for r in coarse])
        y = np.log([r["early_error"] for r in coarse])
        order = float(np.polyfit(x, y, 1)[0])
    return rows, g_d, order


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


@kind("accuracy", ("default_dt",), side_output=_table_beside)
def accuracy(ds, spec, ax=None):
    rows, g_d, order = table(ds)
    default = spec.get("default_dt", 0.005)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    for a, key, label in ((axes[0], "early_error", rf"max |Δσ| for γ ≤ {g_d / 4:.3f} (deterministic window)"),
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
    fig.suptitle(f"What accuracy costs (N = 4096, L = W, rate 5e-2); measured order {order:.2f}")
    fig.tight_layout()
    return fig


def write_table(ds, path, default=0.005):
    rows, g_d, order = table(ds)
    lines = [f"Reference: the finest dt ({rows[-1]['dt']:g}). Trajectories decorrelate at γ_d ≈ {g_d:.3f} "
             f"(the two finest steps differ by 1% of the stress); measured convergence order for γ ≤ γ_d/4: "
             f"{order:.2f}.", "",
             "| dt | time per run [s] | σ error, γ ≤ γ_d/4 | peak σ error | plateau σ error | f⊥(γ=1) error | "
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


@kind("skin")
def skin(ds, spec, ax=None):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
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


@kind("seed_spread")
def seed_spread(ds, spec, ax=None):
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5))).value
    pl = an.plateau(s, (2.0, 3.0))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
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

      * dt (one run per answer, N = 4096, studies/accuracy_cost.toml): the coarsest dt whose
        peak differs from the finest-dt run of the same seed by at most the error, mean over seeds;
      * seeds at N = 4096: n = ceil((s / error)^2) runs (at least 2), s the relative seed spread
        of the peak measured in studies/accuracy_size.toml;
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
              + [f"seeds at N = {n} (spread {100 * spread[n]:.1f} %)" for n in sizes])
    rows = []
    for e in errors:
        ok = [d for d in dts[1:] if dt_err[d] <= e]
        cell = (f"dt = {max(ok):g}: {dt_time[max(ok)]:.0f} s" if ok else
                f"not reachable (smallest error {100 * min(dt_err.values()):.0f} %, at any dt: the seed spread)")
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
