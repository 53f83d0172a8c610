"""The reproduction report: each claim of the paper, our number beside it, a verdict.

``chainshear report`` reads the assembled datasets of the paper's studies from the store (run
them first: ``chainshear run studies/fig*.toml studies/claims_*.toml``) and writes
``<store>/report.md`` with the figures embedded.  Numbers are means over seeds with the seed
standard deviation; verdicts follow fixed, stated criteria.  A claim whose study is missing
is listed as "not run", never guessed.
"""

import os
import time

import numpy as np
import xarray as xr

from . import analysis as an

REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"


def _open(store, name):
    path = os.path.join(store, f"{name}.nc")
    if not os.path.exists(path):
        return None
    with xr.open_dataset(path) as ds:
        return ds.load()


def _ms(da, dim="seed"):
    da = da if dim in da.dims else da.expand_dims(dim)
    m, s = float(da.mean(dim)), float(da.std(dim, ddof=1)) if da.sizes[dim] > 1 else float("nan")
    return m, s


def _fmt(ms, digits=2):
    m, s = ms
    return f"{m:.{digits}f}" + (f" ± {s:.{digits}f}" if np.isfinite(s) else "")


class Report:
    def __init__(self, store):
        self.store = store
        self.rows = []
        self.sections = []

    def claim(self, claim, paper, ours, verdict, why=""):
        self.rows.append((claim, paper, ours, verdict, why))

    def missing(self, claim, study):
        self.rows.append((claim, "", f"study {study} not run", "not run", ""))


def _fig1(r, ds):
    s = ds.sigma_xy
    free = s.sel(chain_length=0)
    end = float(s.strain.max())
    plateau = an.plateau(free, (2.0, end))
    early, late = an.plateau(free, (1.0, 2.0)), an.plateau(free, (end - 1.0, end))
    pm = _ms(plateau)
    r.claim("Chain-free plateau near σ = 2 at γ̇ = 5e-2", "σ ≈ 2.0, mild softening",
            f"σ(2 ≤ γ ≤ {end:g}) = {_fmt(pm)}; σ(1-2) = {_fmt(_ms(early))}, σ({end - 1:g}-{end:g}) = {_fmt(_ms(late))}",
            REPRODUCED if 1.5 < pm[0] < 2.5 and _ms(late)[0] <= _ms(early)[0] else PARTLY,
            "" if _ms(late)[0] <= _ms(early)[0] else
            "the level matches but the stress keeps rising slowly (the band broadens) instead of softening")
    pk = an.peak(s.sel(strain=slice(0, 3.0)))
    peaks = pk.value.mean("seed")
    Ls = list(ds.chain_length.values)
    mono = bool(np.all(np.diff(peaks.values) > -0.05 * peaks.values[:-1]))
    ratio = _ms(pk.value.sel(chain_length=max(Ls)) / plateau)
    r.claim("Overshoot grows with chain length", "peak rises monotonically from L = W/4 to 2W",
            "peak σ: " + ", ".join(f"L={int(L)}: {float(peaks.sel(chain_length=L)):.2f}" for L in Ls),
            REPRODUCED if mono else PARTLY)
    r.claim("L = 2W peak about ten times the chain-free stress", "≈ 10×", f"{_fmt(ratio, 1)}×",
            REPRODUCED if ratio[0] > 7 else (PARTLY if ratio[0] > 3 else NOT),
            "" if ratio[0] > 7 else "our chain stiffness (k_c = 10, not given in the paper) and bead size set the "
            "height; see fig4ab_stiffness for how k_c moves it")
    long = s.sel(chain_length=max(Ls))
    a_long = _ms(an.rise_exponent(long, (0.05, 0.4)))
    a_free = _ms(an.rise_exponent(free, (0.05, 0.4)))
    r.claim("Strain stiffening for L = 2W (σ ∝ γ²), none without a chain",
            "exponent ≈ 2 for L = 2W; mild softening without chain",
            f"exponent over 0.05 ≤ γ ≤ 0.4: L = 2W {_fmt(a_long)}, L = 0 {_fmt(a_free)}",
            REPRODUCED if a_long[0] > 1.3 and a_free[0] < 1.0 else (PARTLY if a_long[0] > a_free[0] else NOT),
            "" if a_long[0] > 1.3 else "the L = 2W rise is steeper than without a chain but close to linear; "
            "with the helix placement (f⊥ ≈ 0.99) the long chain is taut from the start; a slack zigzag "
            "does not give γ² either (placement row)")
    diffs = {int(L): _ms(an.plateau(s.sel(chain_length=L), (end - 1.0, end)) - late) for L in Ls[1:]}
    r.claim("After the peak the stress returns to the chain-free value", "σ(L) → σ(0) at large strain",
            f"σ({end - 1:g} ≤ γ ≤ {end:g}) minus chain-free: " + ", ".join(f"L={k}: {_fmt(v)}" for k, v in diffs.items()),
            REPRODUCED if all(abs(v[0]) < 0.5 for v in diffs.values()) else PARTLY,
            "" if all(abs(v[0]) < 0.5 for v in diffs.values()) else
            "the longest chains are still coming down at the end of the run")
    r.sections.append(("Fig. 1", ["fig1_chain_length-a.png", "fig1_chain_length-b.png", "fig1_chain_length-c.png",
                                  "fig1_chain_length-fperp.png"]))


def _fig3a(r, ds):
    s = ds.sigma_xy
    rates = list(ds.rate.values)
    out = {}
    for rate in rates:
        sr = s.sel(rate=rate)
        end = float(ds.final_strain.sel(rate=rate)) if "final_strain" in ds.coords else 2.0
        free_pl = an.plateau(sr.sel(chain_length=0), (end - 1.0, end))
        ch_pl = an.plateau(sr.sel(chain_length=64), (end - 1.0, end))
        pk_ratio = an.peak(sr.sel(chain_length=64, strain=slice(0, 2))).value / an.peak(
            sr.sel(chain_length=0, strain=slice(0, 2))).value
        out[rate] = (_ms(free_pl), _ms(ch_pl), _ms(pk_ratio))
    slow, fast = min(rates), max(rates)
    r.claim("γ̇ = 1e-3: no overshoot, L = W close to chain-free", "curves almost identical",
            f"peak ratio L=W / L=0: {_fmt(out[slow][2])} at {slow:g}, {_fmt(out[fast][2])} at {fast:g}",
            REPRODUCED if out[slow][2][0] < 1.2 and out[fast][2][0] > out[slow][2][0] + 0.2 else PARTLY,
            "the overshoot is much weaker at the slow rate, but not absent")
    r.claim("Chain-free steady stress higher at γ̇ = 1e-3 than at faster rates", "σ(1e-3) > σ(1e-2), σ(5e-2)",
            ", ".join(f"σ({k:g}) = {_fmt(v[0])}" for k, v in out.items()),
            REPRODUCED if out[slow][0][0] > max(v[0][0] for k, v in out.items() if k != slow) else NOT,
            "" if out[slow][0][0] > max(v[0][0] for k, v in out.items() if k != slow) else
            "in our boundary-driven model the slow run has no band either, but its stress is lower: "
            "the damping stress grows with rate")
    lower = [k for k, v in out.items() if k != slow and v[1][0] < v[0][0]]
    r.claim("Lower large-strain stress with a chain at high rates (lubrication)", "σ(L=W) < σ(0) late, fast rates",
            ", ".join(f"{k:g}: chain {_fmt(v[1])} vs free {_fmt(v[0])}" for k, v in out.items()),
            REPRODUCED if len(lower) == len(rates) - 1 else (PARTLY if lower else NOT),
            "" if len(lower) == len(rates) - 1 else "lower only at " + ", ".join(f"{k:g}" for k in lower) +
            "; not a matter of run length: at 5e-2 the chain sample stays above chain-free up to γ = 12 "
            "(README, notes)")
    r.sections.append(("Fig. 3a", ["fig3a_rate-a.png"]))


def _fig3b(r, ds):
    s = ds.sigma_xy
    path = ds.strain_path.values
    A = 1.0
    period = 4 * A
    res = {}
    for L in ds.chain_length.values:
        peaks = []
        for c in range(int(round(path.max() / period))):
            w = (path >= c * period) & (path < c * period + A + 1e-9)
            peaks.append(s.sel(chain_length=L).isel(strain_path=np.flatnonzero(w)).max("strain_path"))
        res[int(L)] = [_ms(p) for p in peaks]
    ch, fr = res[max(res)], res[0]
    first_excess = ch[0][0] - fr[0][0]
    later_excess = max(c[0] - f[0] for c, f in zip(ch[1:], fr[1:]))
    r.claim("Overshoot only in the first cycle", "chain curve follows the chain-free one after cycle 1",
            "peak of each forward loading, chain − free: " +
            ", ".join(f"cycle {k + 1}: {c[0] - f[0]:+.2f}" for k, (c, f) in enumerate(zip(ch, fr))),
            REPRODUCED if first_excess > 0.5 and later_excess < 0.5 * first_excess else PARTLY)
    r.sections.append(("Fig. 3b", ["fig3b_cyclic-b.png", "fig3b_cyclic-b_path.png"]))


def _fig3c(r, ds):
    v = ds.v_x.isel(profile_strain=0)
    box_y = float(np.nanmax(ds.box_y.values))
    fits = {}
    for L in ds.chain_length.values:
        f = an.decay_length(v.sel(chain_length=L).mean("seed"), box_y, (0.0, 16.0))
        fits[int(L)] = (float(f.decay_length), float(f.r2))
    r.claim("Exponential velocity profile without chain, not with one", "exp fits L = 0; L = W more gradual",
            ", ".join(f"L={L}: ξ = {x:.2f}, r² = {q:.3f}" for L, (x, q) in fits.items()),
            REPRODUCED if fits[0][1] > fits[max(fits)][1] and fits[max(fits)][0] > fits[0][0] else PARTLY,
            "r² of a fit of log|v| over 0-16 from the sliding plane measures how exponential the profile is; "
            "both profiles decay over ~5 length units at γ = 0.05, the chain does not make it visibly more gradual")
    r.sections.append(("Fig. 3c", ["fig3c_profile-c.png"]))


def _fig4(r, ds, caption=None):
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5)))
    ks = list(ds.chain_stiffness.values)
    vals = {float(k): (_ms(pk.value.sel(chain_stiffness=k)), _ms(pk.at.sel(chain_stiffness=k))) for k in ks}
    hv = [vals[k][0][0] for k in sorted(vals)]
    at = [vals[k][1][0] for k in sorted(vals)]
    higher = bool(np.all(np.diff(hv) < 0))
    later = bool(np.all(np.diff(at) < 0))
    r.claim("Softer chains give higher, later peaks (γ̇ = 5e-2)", "peak height and strain fall with k_c",
            "; ".join(f"k_c={k:g}: σ_peak {_fmt(v[0])} at γ {_fmt(v[1])}" for k, v in sorted(vals.items())),
            REPRODUCED if higher and later else (PARTLY if higher or later else NOT),
            "" if later else "the peak strain rises from k_c = 10 to 2.5, but k_c = 10 and 20 peak at the same "
            "strain within the seed spread")
    fp = an.first_crossing(ds.f_perp.isel(chain=0), 0.5)
    r.claim("Softer chains stay perpendicular longer (Fig. 4b)", "f⊥ falls later for soft chains",
            "; ".join(f"k_c={float(k):g}: f⊥ = 1/2 at γ {_fmt(_ms(fp.sel(chain_stiffness=k)))}" for k in ks),
            REPRODUCED if bool(np.all(np.diff([float(fp.sel(chain_stiffness=k).mean()) for k in ks]) < 0)) else PARTLY)
    if caption is not None:
        cp = an.peak(caption.sigma_xy).value.mean("seed") if "seed" in caption.dims else an.peak(caption.sigma_xy).value
        cks = list(caption.chain_stiffness.values)
        c_vals = [float(cp.sel(chain_stiffness=k)) for k in cks]
        same_order = bool(np.all(np.diff(c_vals) < 0))
        r.claim("Fig. 4 at the caption's rate 5e-3 (the text says 5e-2)", "caption: 5e-3",
                "; ".join(f"k_c={float(k):g}: σ_peak {v:.2f}" for k, v in zip(cks, c_vals)),
                "information",
                f"{'the same ordering' if same_order else 'a different ordering'}; spread of peak heights "
                f"{max(c_vals) - min(c_vals):.2f} at 5e-3 against {max(hv) - min(hv):.2f} at 5e-2")
    r.sections.append(("Fig. 4a-b", ["fig4ab_stiffness-a.png", "fig4ab_stiffness-b.png"]))


def _pulled(r, ds):
    F = ds.F_tot
    pk = an.peak(F)
    L = [(int(x), float(pk.value.sel(chain_length=x, chain_stiffness=0.3)), float(pk.at.sel(chain_length=x,
          chain_stiffness=0.3))) for x in ds.chain_length.values]
    K = [(float(k), float(pk.value.sel(chain_length=30, chain_stiffness=k)), float(pk.at.sel(chain_length=30,
          chain_stiffness=k))) for k in sorted(ds.chain_stiffness.values, reverse=True)]
    grows = all(b[1] > a[1] and b[2] > a[2] for a, b in zip(L, L[1:]))
    r.claim("Pulled chain: peak grows and comes later with L (k_c = 0.3)", "L = 10 < 20 < 30",
            ", ".join(f"L={a}: {b:.3f} at t={c:.0f}" for a, b, c in L), REPRODUCED if grows else NOT)
    later = all(b[2] > a[2] for a, b in zip(K, K[1:]))
    higher = all(b[1] > a[1] for a, b in zip(K, K[1:]))
    r.claim("Pulled chain: softer chains peak higher and later (L = 30)", "k_c = 0.3 → 0.2 → 0.1: higher, later",
            ", ".join(f"k_c={a:g}: {b:.3f} at t={c:.0f}" for a, b, c in K),
            REPRODUCED if later and higher else (PARTLY if later or higher else NOT),
            "with the projected drag law (the default); the paper's formula read literally gives later "
            "but not higher peaks: see the drag-law row" if higher else
            "later, yes; but not higher with this study's drag law (see the drag-law row)")
    scenes = _task_scenes(ds)
    settle = []
    for x in ds.chain_length.values:
        sc = scenes[(("chain_length", int(x)), ("chain_stiffness", 0.3))]
        settle.append((int(x), float(F.sel(chain_length=x, chain_stiffness=0.3).isel(pull_time=-1)),
                       sc["damping"] * sc["velocity"] * (x - 1)))
    r.claim("Pulled chain: long-time force is the drag of the aligned chain", "(implied)",
            ", ".join(f"L={a}: {b:.3f} vs η v (L−1) = {c:.3f}" for a, b, c in settle)
            + f" at t = {float(F.pull_time[-1]):.0f}",
            REPRODUCED if all(abs(b - c) < 0.03 * c for a, b, c in settle) else PARTLY)
    if "bead_x" in ds:
        cfg = ds.sel(chain_length=30, chain_stiffness=0.3)
        dx = (cfg.bead_x - cfg.bead_x.isel(bead=0)).isel(bead=slice(1, None))
        dy = (cfg.bead_y - cfg.bead_y.isel(bead=0)).isel(bead=slice(1, None))
        t = cfg.configuration_pull_time.values
        fp = ds.f_perp.sel(chain_length=30, chain_stiffness=0.3)
        rows = [(float(t[k]), float((dx.isel(configuration_pull_time=k) < 0).mean()),
                 float(abs(dy.isel(configuration_pull_time=k)).max()),
                 float(fp.sel(pull_time=t[k], method="nearest"))) for k in range(len(t))]
        trails = rows[-1][1] == 1.0 and rows[-1][3] < 0.1 and rows[0][3] > 0.99
        r.claim("Pulled chain: the chain gradually moves to flow behind the driven bead (Fig. 3d)",
                "chain swings behind the driven bead",
                "L = 30, k_c = 0.3: " + ", ".join(f"t={a:.0f}: {100 * b:.0f}% behind, depth {c:.1f}, f⊥ {d:.2f}"
                                                 for a, b, c, d in rows[::max(1, len(rows) // 4)]),
                REPRODUCED if trails else PARTLY)
    r.sections.append(("Figs. 3d, 4c, 4d", ["fig3d_4cd_pulled-3d.png", "fig3d_4cd_pulled-4c.png",
                                            "fig3d_4cd_pulled-4d.png"]))


def _task_scenes(ds):
    """{((dim, value), ...): resolved scene dict} of the study a dataset was assembled from."""
    import tomllib

    from .study import parse_study

    text = ds.attrs["study_text"]
    st = parse_study(tomllib.loads(text), text=text, default_name=ds.attrs.get("study_name", "study"))
    return {tuple((d, t.coords[d]) for d, _ in st.dims): t.scene for t in st.tasks}


def _drag_law(r, ds):
    pk = an.peak(ds.F_tot)
    ks = sorted(ds.chain_stiffness.values, reverse=True)
    parts, higher = [], {}
    for law in ds.drag_law.values:
        h = [float(pk.value.sel(drag_law=law, chain_stiffness=k)) for k in ks]
        higher[str(law)] = all(b > a for a, b in zip(h, h[1:]))
        parts.append(f"{law}: " + " → ".join(f"{v:.2f}" for v in h))
    r.claim("Pulled chain: which drag law gives higher peaks for softer chains (L = 30)",
            "k_c = 0.3 → 0.2 → 0.1: higher", "; ".join(parts), "information",
            "softer-higher with: " + (", ".join(k for k, v in higher.items() if v) or "none")
            + "; the paper's f ∝ δy v_x is the x part of every law; the projected one resists "
            "the chain's rise by its horizontal extent (c |δx| v_y), the isotropic one by its vertical extent")
    r.sections.append(("Pulled chain: drag laws", ["claims_pulled_drag_law-projected.png",
                                                   "claims_pulled_drag_law-horizontal.png"]))


def _two_chains(r, ds):
    pk = an.peak(ds.sigma_xy.sel(strain=slice(0, 2.5))).value
    base = an.plateau(ds.sigma_xy.sel(n_chains=0), (2.0, 3.0))
    one, two = _ms(pk.sel(n_chains=1)), _ms(pk.sel(n_chains=2))
    excess = _ms((pk.sel(n_chains=2) - base) / (pk.sel(n_chains=1) - base))
    r.claim("Two L = W chains: twice the stress of one", "σ(2 chains) = 2 σ(1 chain)",
            f"peak σ: one {_fmt(one)}, two {_fmt(two)} (ratio {two[0] / one[0]:.2f}); excess over chain-free: "
            f"ratio {_fmt(excess)}",
            REPRODUCED if 1.7 < excess[0] < 2.3 else (PARTLY if excess[0] > 1.2 else NOT),
            "the paper's 'twice as large' reads best as the excess over the chain-free stress")
    r.sections.append(("Two chains", ["claims_two_chains-lines0.png"]))


def _orientation(r, ds):
    p = an.peak(ds.sigma_xy.sel(strain=slice(0, 2.5)))
    th = [float(t) for t in ds.orientation.values]
    vals = [(t, _ms(p.value.sel(orientation=t))) for t in th]
    best = max(vals, key=lambda v: v[1][0])[0]
    r.claim("Strongest when the chain starts perpendicular", "maximum at 90°",
            ", ".join(f"{a:g}°: {_fmt(b)}" for a, b in vals), REPRODUCED if best == 90.0 else NOT,
            "" if best == 90.0 else
            f"maximum at {best:g}°. Aligned chains (0°) do nothing, as in the paper. The boundary drive "
            "concentrates the shear at the sliding plane, so the chain crossing it is loaded by the relative "
            "displacement of its two halves: tilted with the shear (θ < 90°) that stretches it at first order, "
            "perpendicular only at second order, tilted against it (θ > 90°) it is first compressed and "
            "rotates through 90° before it is stretched. The peak strains (next row), growing steadily "
            "from 30° to 150°, are consistent with that reading; the paper shows no angle scan to compare")
    at = [(t, _ms(p.at.sel(orientation=t))) for t in th]
    mirror = [(t, 180.0 - t) for t in th if 0 < t < 90 and (180.0 - t) in th]
    r.claim("Orientation: where the peak occurs, and tilts with vs against the shear", "(paper silent)",
            "peak at γ: " + ", ".join(f"{a:g}°: {_fmt(b)}" for a, b in at)
            + ("; mirror pairs (peak σ): " + ", ".join(
                f"{a:g}° {_fmt(_ms(p.value.sel(orientation=a)))} vs {b:g}° {_fmt(_ms(p.value.sel(orientation=b)))}"
                for a, b in mirror) if mirror else ""),
            "information", "a chain and its mirror image are not equivalent under shear")
    r.sections.append(("Orientation", ["claims_orientation-lines0.png", "claims_orientation-peaks.png"]))


def _placement(r, ds):
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5)))
    free = _ms(an.plateau(s.sel(case=0), (2.0, 3.0)))
    parts = []
    for k, name in ((1, "helix"), (2, "zigzag")):
        excess = s.sel(case=k) - s.sel(case=0).mean("seed")
        parts.append(f"{name}: peak {_fmt(_ms(pk.value.sel(case=k)))} ({_ms(pk.value.sel(case=k))[0] / free[0]:.1f}× "
                     f"chain-free) at γ {_fmt(_ms(pk.at.sel(case=k)))}, exponent of σ over 0.05-0.4 "
                     f"{_fmt(_ms(an.rise_exponent(s.sel(case=k), (0.05, 0.4))))}, of the excess over 0.2-1 "
                     f"{_fmt(_ms(an.rise_exponent(excess, (0.2, 1.0))))}")
    r.claim("Model choice: how an L = 2W chain is laid", "≈ 10× peak and σ ∝ γ² (placement not given)",
            "; ".join(parts), "information",
            "compare the peak ratios with the paper's ≈ 10 and the σ exponents with its 2: the taut helix "
            "(the default) is the reading that gives the peak; the slack of the zigzag costs most of it")
    r.sections.append(("Long-chain placement", ["claims_long_chain_placement-lines0.png",
                                                 "claims_long_chain_placement-rise.png"]))


def _position(r, ds):
    pk = an.peak(ds.sigma_xy.sel(strain=slice(0, 2.5))).value
    v = [_ms(pk.sel(case=k)) for k in range(3)]
    r.claim("Model choice: chain on the sliding plane vs centred in the box", "(paper silent)",
            f"peak σ: no chain {_fmt(v[0])}, crossing the sliding plane {_fmt(v[1])}, centred {_fmt(v[2])}",
            "information", "the overshoot needs the chain to cross the plane where the band forms; "
            "centred in the box its free ends meet at that plane and it does little")
    r.sections.append(("Chain position", ["claims_position-lines0.png"]))


def _migration(r, ds, particles):
    if particles is None:
        return
    p = particles.isel(seed=0) if "seed" in particles.dims else particles
    dim = [d for d in p.dims if d.startswith("snapshot_")][0]
    chain = p.chain_id.values >= 0
    box = float(np.nanmax(ds.box_y.values))
    out = []
    for target in (0.013, 0.625, 2.0):
        k = int(np.argmin(np.abs(p[dim].values - target)))
        y = p.y.isel({dim: k}).values[chain]
        d = np.minimum(y, box - y)
        out.append((float(p[dim].values[k]), float(np.mean(d < 6.0))))
    r.claim("The chain migrates into the shear band", "fully in the band at γ = 2",
            ", ".join(f"γ={a:.3g}: {100 * b:.0f}% of beads within 6 of the sliding plane" for a, b in out),
            REPRODUCED if out[-1][1] > 0.8 and out[0][1] < 0.4 else PARTLY)
    r.sections.append(("Fig. 2", ["fig2_snapshots-configurations.png", "fig2_snapshots-stress.png"]))


def _change(a, b, what):
    """'what rises/falls from a to b' or 'what does not change beyond the seed spread'."""
    (m0, s0), (m1, s1) = a, b
    spread = float(np.hypot(np.nan_to_num(s0), np.nan_to_num(s1)))
    if abs(m1 - m0) <= spread:
        return f"{what} does not change beyond the seed spread ({m0:.2f} vs {m1:.2f})"
    return f"{what} {'rises' if m1 > m0 else 'falls'} from {m0:.2f} to {m1:.2f}"


def _bending(r, ds):
    """Extension: the overshoot against the bending rigidity, set beside Fig. 4's k_c trend."""
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5)))
    late = an.plateau(s, (2.0, 3.0))
    fp = an.first_crossing(ds.f_perp.isel(chain=0), 0.5)
    ks = [float(k) for k in ds.chain_bending.values]
    sel = [{"chain_bending": k} for k in ks]
    parts = [f"{k:g}: σ_peak {_fmt(_ms(pk.value.sel(q)))} at γ {_fmt(_ms(pk.at.sel(q)))}, σ(2-3) "
             f"{_fmt(_ms(late.sel(q)))}, f⊥ = 1/2 at γ {_fmt(_ms(fp.sel(q)))}" for k, q in zip(ks, sel)]
    trend = "; ".join([_change(_ms(pk.value.sel(sel[0])), _ms(pk.value.sel(sel[-1])), "the peak"),
                       _change(_ms(pk.at.sel(sel[0])), _ms(pk.at.sel(sel[-1])), "its strain"),
                       _change(_ms(late.sel(sel[0])), _ms(late.sel(sel[-1])), "the stress after it")])
    r.claim("Extension: bending rigidity of the chain (chains.bending)", "(not in the paper; k_c: softer "
            "bonds give higher, later peaks)", "; ".join(parts), "information",
            f"from bending {ks[0]:g} to {ks[-1]:g}: {trend}; compare with k_c's effect in Fig. 4a")
    r.sections.append(("Extension: bending rigidity", ["ext_bending-lines0.png", "ext_bending-peaks.png"]))


def _breaking(r, ds):
    """Extension: breakable bonds -- the peak, the stress after it and how many bonds broke."""
    s = ds.sigma_xy
    pk = an.peak(s.sel(strain=slice(0, 2.5)))
    late = an.plateau(s, (2.0, 3.0))
    nb = ds.broken_bonds.isel(chain=0)
    first = an.first_crossing(nb, 0.5, downward=False)
    parts = []
    for e in [float(v) for v in ds.break_strain.values]:
        parts.append(f"ε_break {e:g}: σ_peak {_fmt(_ms(pk.value.sel(break_strain=e)))}, σ(2-3) "
                     f"{_fmt(_ms(late.sel(break_strain=e)))}, broken bonds at γ = 3: "
                     f"{_fmt(_ms(nb.sel(break_strain=e).isel(strain=-1)), 1)}, first break at γ "
                     f"{_fmt(_ms(first.sel(break_strain=e)))}")
    end = nb.isel(strain=-1)
    breaking = end.where(end > 0)
    single = float((breaking == 1).sum() / max(int(breaking.count()), 1))
    r.claim("Extension: breakable bonds (chains.break_strain)", "experiments: the post-peak drop comes from "
            "chains breaking (the paper's model cannot break)", "; ".join(parts), "information",
            f"in {100 * single:.0f}% of the samples where bonds broke exactly one broke, and the stress fell "
            "at once; ε_break = 1.0 is never reached and stands for "
            "unbreakable bonds; a nan first-break strain means no bond broke in that sample")
    r.sections.append(("Extension: breakable bonds", ["ext_breaking-lines0.png", "ext_breaking-broken.png",
                                                      "ext_breaking-peaks.png"]))


def _accuracy_on_demand(r, fixed, target):
    """Fig. 4a-b with fixed seeds beside the same scenes run to a stated accuracy: per point the
    seeds, each target quantity's mean and standard error; the core time of each."""
    import json

    acc = json.loads(target.attrs["accuracy_targets"])
    targets = acc["targets"]
    ks = [float(k) for k in target.chain_stiffness.values]
    fpk = an.peak(fixed.sigma_xy)  # measured as the target measures it (whole run, no window)
    fq = {"sigma_xy_peak": fpk.value, "sigma_xy_peak_strain": fpk.at}
    head = ["k_c", "fixed: seeds"] + [f"fixed: {t['variable']} {t['quantity']}" for t in targets] + \
        ["target: seeds"] + [f"target: {t['variable']} {t['quantity']}" for t in targets] + ["target met"]
    lines = ["Targets: " + "; ".join(f"{t['variable']} {t['quantity']} to a "
                                    + (f"relative standard error of {100 * t['relative_error']:g} %"
                                       if "relative_error" in t else f"standard error of {t['absolute_error']:g}")
                                    for t in targets)
             + f" ({acc['min_seeds']} to {acc['max_seeds']} seeds per point). Values are "
               "mean ± standard error over seeds; a relative error in parentheses.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def cell(m, e):
        return f"{m:.3f} ± {e:.3f} ({100 * e / abs(m):.1f} %)" if np.isfinite(e) else f"{m:.3f}"

    worst_fixed = {}
    errs = {}  # name -> (fixed errors, target errors, allowed) per point, for the figure
    for k in ks:
        row = [f"{k:g}", str(int(fixed.sizes["seed"]))]
        for t in targets:
            name = f"{t['variable']}_{t['quantity']}"
            sp = an.seed_spread(fq[name].sel(chain_stiffness=k))
            m, e = float(sp["mean"]), float(sp["sem"])
            allowed = t["relative_error"] * abs(m) if "relative_error" in t else t["absolute_error"]
            worst_fixed[name] = max(worst_fixed.get(name, 0.0), e / allowed)
            errs.setdefault(name, ([], [], []))[0].append(e)
            errs[name][2].append(allowed)
            row.append(cell(m, e))
        row.append(str(int(target.n_seeds.sel(chain_stiffness=k))))
        for t in targets:
            name = f"{t['variable']}_{t['quantity']}"
            e = float(target[f"{name}_error"].sel(chain_stiffness=k))
            errs[name][1].append(e)
            row.append(cell(float(target[name].sel(chain_stiffness=k)), e))
        row.append({1: "yes", 0: "no (max_seeds)"}.get(int(target.target_met.sel(chain_stiffness=k)), "incomplete"))
        lines.append("| " + " | ".join(row) + " |")
    t_fixed = float(np.nansum(fixed.wall_time.values))
    used = target.task_status == 1
    t_target = float(np.nansum(target.wall_time.where(used).values))
    n_target = int(used.sum())
    per_task = t_target / max(n_target, 1)
    n_uniform = int(target.n_seeds.max())
    lines += ["", f"Core time (sum of task wall times, packing preparation excluded): fixed seeds "
              f"{fixed.sizes['seed']} per point, {int((fixed.task_status == 1).sum())} runs, {t_fixed:.0f} s; "
              f"to the target {n_target} runs, {t_target:.0f} s. Fixed seeds that meet the target at every point "
              f"would need the most any point needed, {n_uniform} per point: {n_uniform * len(ks)} runs, "
              f"~{n_uniform * len(ks) * per_task:.0f} s."]
    met = int((target.target_met == 1).sum())
    r.claim("Accuracy on demand: Fig. 4a-b to a stated error", "(tool)",
            f"{met} of {len(ks)} points meet every target with {', '.join(str(int(n)) for n in target.n_seeds.values)} "
            f"seeds ({n_target} runs, {t_target:.0f} core-s) where 3 fixed seeds miss it by up to "
            f"{max(worst_fixed.values()):.1f}x and uniform seeds would take {n_uniform * len(ks)} runs",
            "information")
    _error_figure(r.store, ks, errs, target.n_seeds.values, fixed.sizes["seed"])
    r.sections.append(("Accuracy on demand (Fig. 4a-b)", ["accuracy_on_demand.png", "fig4ab_stiffness_target-peaks.png",
                                                          "fig4ab_stiffness_target-a.png"], lines))


def _error_figure(store, ks, errs, n_target, n_fixed):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(errs), figsize=(5 * len(errs), 3.8), squeeze=False)
    x = np.arange(len(ks))
    for a, (name, (fe, te, allowed)) in zip(axes[0], errs.items()):
        a.bar(x - 0.2, fe, 0.4, label=f"{n_fixed} fixed seeds")
        a.bar(x + 0.2, te, 0.4, label="accuracy target")
        a.plot(x, allowed, "k_", ms=30, mew=2, label="target")
        for xi, ti, ni in zip(x, te, n_target):
            a.annotate(f"{int(ni)}", (xi + 0.2, ti), ha="center", va="bottom", fontsize=8)
        a.set_xticks(x, [f"k_c = {k:g}" for k in ks])
        a.set_ylabel(f"standard error of {name}")
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=8)
    fig.suptitle("Fig. 4a-b: achieved error per point, fixed seeds vs an accuracy target (seeds marked)", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.join(store, "figures"), exist_ok=True)
    fig.savefig(os.path.join(store, "figures", "accuracy_on_demand.png"), dpi=120)
    plt.close(fig)


def _ways_to_pay(r, cost, size):
    from .accuracy import ways_to_pay

    header, rows = ways_to_pay(cost, size)
    lines = ["What a relative standard error of the L = W peak stress costs in core time, paid by a finer dt "
             "(one run), by seeds at N = 4096, or by seeds at another size (L = W at every size). Cheapest in "
             "bold. Seed counts come from spreads of 4 seeds per size, estimates to about ±35 %.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    r.sections.append(("What an error costs: dt, N or seeds", ["accuracy_cost-error_vs_time.png",
                                                               "accuracy_size-seed_spread.png"], lines))


def _time_steps(ds):
    """The time steps a study's tasks ran at (its tasks' resolved scenes, :func:`_task_scenes`: a
    [sweep] axis, [scene.numerics] or the scene kind's default), e.g. "0.005, 0.01"; "?" if
    unreadable."""
    try:
        # the sheared packing keeps dt in its numerics, the pulled chain at the top level
        dts = sorted({float(sc["numerics"]["dt"] if "numerics" in sc else sc["dt"])
                      for sc in _task_scenes(ds).values()})
    except Exception:  # an old dataset, or a file this version no longer reads: the table still prints
        return "?"
    return ", ".join(f"{v:g}" for v in dts)


def write_report(studies, store):
    """Write ``<store>/report.md``; ``studies`` is ignored beyond naming (the paper's set is fixed)."""
    r = Report(store)
    plan = [
        ("fig1_chain_length", _fig1), ("fig3a_rate", _fig3a), ("fig3b_cyclic", _fig3b), ("fig3c_profile", _fig3c),
        ("fig3d_4cd_pulled", _pulled), ("claims_pulled_drag_law", _drag_law), ("claims_two_chains", _two_chains),
        ("claims_orientation", _orientation), ("claims_position", _position),
        ("claims_long_chain_placement", _placement), ("ext_bending", _bending), ("ext_breaking", _breaking),
    ]
    timing = []
    for name, fn in plan:
        ds = _open(store, name)
        if ds is None:
            r.missing(name.replace("_", " "), name)
            continue
        fn(r, ds)
        timing.append((name, ds))
    ds4 = _open(store, "fig4ab_stiffness")
    if ds4 is not None:
        _fig4(r, ds4, _open(store, "fig4ab_stiffness_caption_rate"))
        timing.append(("fig4ab_stiffness", ds4))
        cap = _open(store, "fig4ab_stiffness_caption_rate")
        if cap is not None:
            timing.append(("fig4ab_stiffness_caption_rate", cap))
    else:
        r.missing("Fig. 4a-b", "fig4ab_stiffness")
    ds4t = _open(store, "fig4ab_stiffness_target")
    if ds4 is not None and ds4t is not None:
        _accuracy_on_demand(r, ds4, ds4t)
        timing.append(("fig4ab_stiffness_target", ds4t))
    cost, size = _open(store, "accuracy_cost"), _open(store, "accuracy_size")
    if cost is not None and size is not None:
        _ways_to_pay(r, cost, size)
    ds2 = _open(store, "fig2_snapshots")
    if ds2 is not None:
        ppath = os.path.join(store, "fig2_snapshots_particles.nc")
        parts = xr.open_dataset(ppath).load() if os.path.exists(ppath) else None
        _migration(r, ds2, parts)
        timing.append(("fig2_snapshots", ds2))
    lines = ["# chainshear reproduction report", "",
             f"Regev & Reichhardt, *Rheology and Shear Band Suppression in Particle and Chain Mixtures*. "
             f"Generated {time.strftime('%Y-%m-%d %H:%M')} from the datasets in `{store}`. Numbers are means "
             "over seeds ± the seed standard deviation.", "",
             "| claim | paper | chainshear | verdict | note |", "|---|---|---|---|---|"]
    for c, p, o, v, w in r.rows:
        lines.append(f"| {c} | {p} | {o} | **{v}** | {w} |")
    lines += ["", "## Cost of each study", "", "| study | tasks | time step dt | core-seconds (sum of task wall "
              "times) | wall time of the last run that computed |", "|---|---|---|---|---|"]
    for name, ds in timing:
        used = ds.task_status == 1  # an accuracy study's unneeded seeds are not its cost
        wall = float(np.nansum(ds.wall_time.where(used).values))
        n_cut = int(((ds.cut_from_task != "") & used).sum()) if "cut_from_task" in ds else 0
        tasks = f"{int(used.sum())}" + (f" ({n_cut} cut from longer runs)" if n_cut else "")
        lines.append(f"| {name} | {tasks} | {_time_steps(ds)} | {wall:.0f} | "
                     f"{float(ds.attrs.get('run_elapsed_s', float('nan'))):.0f} s |")
    for title, figs, *text in r.sections:
        lines += ["", f"## {title}", ""]
        if text:
            lines += text[0] + [""]
        for f in figs:
            if os.path.exists(os.path.join(store, "figures", f)):
                lines.append(f"![{f}](figures/{f})")
    path = os.path.join(store, "report.md")
    from .store import write_text

    write_text("\n".join(lines) + "\n", path)
    return path
