"""``chainshear crosscheck``: one task of a study in chainshear and in LAMMPS, side by side.

From the same prepared packing, both engines shear the task's scene from rest; the command
prints and plots both sigma(gamma), the strain window over which they agree (|difference| at
most ``tol`` x the largest |sigma|) and by how much, and each engine's time.  Past that window
chaos decorrelates the trajectories (the integrators differ at O(dt)), so ``--seeds N`` compares
what users report instead: the seed-averaged peak and plateau of each engine, with their spreads.
"""

import os
import time

import numpy as np
import xarray as xr

from chainshear.engine import lammps
from chainshear.engine import StressSampling, prepare, run

from . import analysis as an
from .store import save_figure
from .study import StudyError


def select_task(study, sel, allow_free=()):
    """The task of ``study`` at ``sel`` ({dim: value}); every dimension with more than one value
    must be selected, except those in ``allow_free`` (which take their first value)."""
    for d in sel:
        if d not in [name for name, _ in study.dims]:
            raise StudyError(f"--sel {d}=...: {study.name} has no dimension {d}. Fix: use one of "
                             f"{', '.join(name for name, _ in study.dims) or '(none: drop --sel)'}")
    want = {}
    for d, values in study.dims:
        if d in sel:
            match = [v for v in values if np.isclose(float(v), float(sel[d])) or v == sel[d]]
            if not match:
                raise StudyError(f"--sel {d}={sel[d]}: not a value of the sweep. Fix: use one of {values}")
            want[d] = match[0]
        elif len(values) == 1 or d in allow_free:
            want[d] = values[0]
        else:
            raise StudyError(f"--sel: {study.name} has {len(values)} values of {d}. Fix: choose one, e.g. "
                             f"--sel {d}={values[0]}")
    for t in study.tasks:
        if all(t.coords[d] == v for d, v in want.items()):
            return t
    raise StudyError(f"--sel {sel}: no task there")


def _both(scene, packing, every):
    t0 = time.perf_counter()
    ours = run(scene, packing=packing)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    with lammps.LammpsRun(scene, packing) as lr:
        strain, theirs = lr.shear(every=every)
    t_lmp = time.perf_counter() - t0
    if not np.allclose(strain, ours.strain):
        raise RuntimeError("the two engines sampled different strains")
    return ours.strain, ours.sigma_xy, theirs, t_ours, t_lmp


def _scene_for(task, seed=None):
    scene = task.build_scene()
    lammps.check_expressible(scene)
    obs = scene.observables
    every = obs.sigma_xy.every if obs.sigma_xy is not None and obs.sigma_xy.every > 0 else 0.01
    scene = scene.replace(observables=obs.__class__(sigma_xy=StressSampling(every=every)))
    if seed is not None:
        scene = scene.replace(seed=seed)
    return scene, every


def crosscheck(study, sel, out_dir, tol=0.02, seeds=0, log=print):
    """Run the cross-check; returns a dict of what it found (and writes the figure)."""
    if not lammps.available():
        raise StudyError('crosscheck needs LAMMPS. Fix: pip install ".[lammps]" (the lammps and mpich wheels)')
    task = select_task(study, sel, allow_free=("seed",) if seeds else ())
    scene, every = _scene_for(task)
    label = ", ".join(f"{k}={v}" for k, v in task.coords.items()) or "the base scene"
    log(f"{study.name} ({label}): N = {scene.n_particles}, rate {scene.protocol.rate:g}, dt {scene.numerics.dt:g}, "
        f"to strain {scene.protocol.strain:g}; LAMMPS {lammps.version()}")
    t0 = time.perf_counter()
    packing = prepare(scene)
    log(f"  preparation (FIRE, once for both engines): {time.perf_counter() - t0:.1f} s")
    g, ours, theirs, t_ours, t_lmp = _both(scene, packing, every)
    window = lammps.agreement_window(g, ours, theirs, tol)
    scale = float(np.abs(theirs).max())
    inside = g <= (window if np.isfinite(window) else -1.0)
    worst = float(np.abs(ours - theirs)[inside].max()) if inside.any() else float("nan")
    steps = int(round(scene.protocol.strain / (scene.protocol.rate * scene.numerics.dt)))
    log(f"  chainshear: {t_ours:.2f} s ({scene.n_particles * steps / t_ours / 1e6:.1f} M particle-steps/s), "
        f"LAMMPS: {t_lmp:.2f} s ({scene.n_particles * steps / t_lmp / 1e6:.1f} M particle-steps/s); "
        "whole runs from rest, LAMMPS' set-up included")
    log(f"  agree within {100 * tol:g}% of max|sigma| = {scale:.3g} up to strain {window:.3g} "
        f"(largest difference there {worst:.3g}, {100 * worst / scale:.2g}%)")
    marks = np.linspace(0, len(g) - 1, 9).astype(int)
    log("  strain   chainshear   LAMMPS")
    for k in marks:
        log(f"  {g[k]:6.3f} {ours[k]:12.5f} {theirs[k]:10.5f}")
    found = {"window": window, "max_difference": worst, "scale": scale, "time_chainshear": t_ours,
             "time_lammps": t_lmp, "strain": g, "chainshear": ours, "lammps": theirs}
    if seeds:
        found.update(_seed_statistics(study, task, seeds, log))
    found["figure"] = _figure(study, label, found, tol, out_dir)
    log(f"  figure {os.path.relpath(found['figure'])}")
    return found


def _seed_statistics(study, task, n, log):
    """Seed-averaged peak and plateau of both engines (seeds 0 .. n-1)."""
    curves = {"chainshear": [], "lammps": []}
    for seed in range(n):
        scene, every = _scene_for(task, seed=seed)
        g, ours, theirs, _, _ = _both(scene, prepare(scene), every)
        curves["chainshear"].append(ours)
        curves["lammps"].append(theirs)
    end = float(g[-1])
    win = (0.5 * end, end)
    stats = {}
    for name, cs in curves.items():
        da = xr.DataArray(np.array(cs), dims=("seed", "strain"), coords={"strain": g})
        pk = an.peak(da)
        stats[name] = {"peak": an.seed_spread(pk.value), "peak_strain": an.seed_spread(pk.at),
                       "plateau": an.seed_spread(an.plateau(da, win))}
    log(f"  over {n} seeds (mean ± standard error; plateau over strain {win[0]:g}-{win[1]:g}):")
    agree = {}
    for q in ("peak", "peak_strain", "plateau"):
        a, b = stats["chainshear"][q], stats["lammps"][q]
        diff = float(a["mean"] - b["mean"])
        se = float(np.hypot(a["sem"], b["sem"]))
        agree[q] = bool(abs(diff) <= 2.0 * se) if np.isfinite(se) else False
        log(f"    {q:12s} chainshear {float(a['mean']):.3f} ± {float(a['sem']):.3f}   LAMMPS {float(b['mean']):.3f} ± "
            f"{float(b['sem']):.3f}   {'agree' if agree[q] else 'DIFFER'} (|difference| {abs(diff):.3f} vs 2 x "
            f"combined error {2 * se:.3f})")
    return {"seeds": n, "seed_statistics": stats, "statistics_agree": agree}


def _figure(study, label, found, tol, out_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = found["strain"]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    a.plot(g, found["chainshear"], label=f"chainshear ({found['time_chainshear']:.1f} s)")
    a.plot(g, found["lammps"], "--", label=f"LAMMPS ({found['time_lammps']:.1f} s)")
    if np.isfinite(found["window"]):
        for ax in (a, b):
            ax.axvline(found["window"], color="grey", lw=0.8)
    a.set_ylabel(r"$\sigma_{xy}$ [force / length]")
    a.set_title(f"{study.name}: {label}")
    a.legend()
    b.plot(g, found["chainshear"] - found["lammps"], color="k", lw=0.8)
    b.axhline(tol * found["scale"], color="grey", ls=":")
    b.axhline(-tol * found["scale"], color="grey", ls=":")
    b.set_ylabel("difference")
    b.set_xlabel(r"$\gamma$")
    fig.tight_layout()
    os.makedirs(os.path.join(out_dir, "figures"), exist_ok=True)
    tag = label.replace(", ", "-").replace("=", "").replace(" ", "_")
    path = os.path.join(out_dir, "figures", f"crosscheck-{study.name}-{tag}.png")
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
