"""Engine benchmark: prints speed figures (never asserted in tests).

    chainshear bench            (or: python -m chainshear.engine.bench)
    chainshear bench --vs-lammps
    chainshear bench --threads 1,2 [--sizes 4096,65536,262144] [--save F.json]
    chainshear bench --pool A.json B.json ...   (saved rounds pooled: :func:`pool`)

0. Whole runs, the headline: the paper's scenes sheared from rest as a user runs them (the
   model built, the neighbour list built, every step), on one pinned core, with the kernels
   compiled beforehand (as the pipeline's warm-up does) and the preparation (FIRE) listed
   apart; with the neighbour-list rebuild counts.  ``--vs-lammps`` runs each Fig. 1 scene in
   LAMMPS too, one after the other in the same process, on the same packing, and prints the
   ratio.  Everything below is a best-of-repeats window, labelled as such.
1. JIT cost: a first run in a fresh process with an empty numba cache (cold) and again with
   the cache filled (warm).
2. The Fig. 1 scene (N = 4096, rate 5e-2, default dt) without and with a 64-bead chain, on one
   core: particle-steps per second of the sheared dynamics (preparation excluded).
3. What each effect costs: contacts only, then chain bonds, then each observable at its
   default cadence of 0.01 strain -- a scene pays only for what it declares.
4. Size scaling N = 1024 ... 65536 (cost per particle-step relative to N = 4096).
Timings are the best of several repeats: this machine's speed varies from run to run.
"""

import contextlib
import itertools
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from . import kinds
from .errors import SceneError
from .observe import SHEARED
from .packing import prepare
from .scene import Chains, Numerics, Observables, Protocol, Scene
from .sheared import ShearedPacking
from .simulate import schedule


def _mpss(scene, steps, repeats=3, packing=None):
    pk = packing or prepare(scene)
    sim = ShearedPacking(scene, pk)
    sim.advance(min(500, steps))  # warm up: compile, let the band start
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        sim.advance(steps)
        best = min(best, time.perf_counter() - t)
    return pk.n * steps / best / 1e6, sim


def _observable_cost(scene, packing, name, steps):
    """Seconds per strain unit an observable adds at its cadence (measured per call)."""
    sim = ShearedPacking(scene, packing)
    sim.advance(200)
    sim.ready()
    spec = getattr(scene.observables, name)
    reps = 200
    measure = SHEARED[name].measure
    measure(sim, spec, {})
    t = time.perf_counter()
    for _ in range(reps):
        measure(sim, spec, {})
    per_call = (time.perf_counter() - t) / reps
    calls_per_strain = 1.0 / spec.every
    return per_call * calls_per_strain


def _term_costs(scene, packing):
    """{term: seconds per step} of each declared force term's kernel alone."""
    sim = ShearedPacking(scene, packing)
    sim.advance(200)
    sim.ready()
    frame = sim.frame()
    out = {}
    for term, p in zip(sim.terms, sim.params):
        kernel = type(term).forces  # from the class: a jitted function read from an instance binds it as a method
        if kernel is None:  # a rule with no force of its own (bond breaking)
            continue
        reps = 20000 if term.name != "contacts" else 200
        kernel(p, frame, sim.force)
        t = time.perf_counter()
        for _ in range(reps):
            kernel(p, frame, sim.force)
        out[term.name] = (time.perf_counter() - t) / reps
    return out


def jit_times():
    code = ("import time; t=time.perf_counter(); import chainshear.engine as engine; "
            "engine.run(engine.Scene(n_particles=64, chains=engine.Chains(length=6), "
            "protocol=engine.Protocol(rate=0.5, strain=0.01))); print(time.perf_counter()-t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
            out.append(float(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else float("nan"))
    return out


def _pin_one_core():
    """Pin this process to one core; returns (core, the affinity to restore) or (None, None)."""
    try:
        before = os.sched_getaffinity(0)
        core = min(before)
        os.sched_setaffinity(0, {core})
        return core, before
    except (AttributeError, OSError):
        return None, None


def whole_run_scenes(quick=False):
    """(label, scene) of the whole-run table: Fig. 1 at L = 0, W, 2W; a cyclic run; large boxes."""
    fig1 = Scene(n_particles=4096, protocol=Protocol(rate=0.05, strain=2.0), observables=Observables(sigma_xy=None))
    out = [("Fig. 1, no chain", fig1), ("Fig. 1, L = W = 64", fig1.replace(chains=Chains(count=1, length=64))),
           ("Fig. 1, L = 2W = 128", fig1.replace(chains=Chains(count=1, length=128)))]
    out.append(("cyclic, L = W, A = 1, 1 cycle", fig1.replace(chains=Chains(count=1, length=64),
                                                              protocol=Protocol(kind="cyclic", rate=0.05, cycles=1))))
    out.append(("N = 16384, no chain", fig1.replace(n_particles=16384)))
    if not quick:
        out.append(("N = 65536, no chain", fig1.replace(n_particles=65536)))
    return out


def whole_runs(quick=False, vs_lammps=False, scenes=None, repeat=1):
    """Print (and return) the whole-run table.  ``repeat`` > 1: each scene's whole run that many
    times (alternating with LAMMPS' when ``vs_lammps``), the table showing the median run and the
    range of the ratios of the runs made side by side."""
    core, before = _pin_one_core()
    try:
        return _whole_runs(quick, vs_lammps, scenes, core, max(1, int(repeat)))
    finally:
        if before is not None:
            os.sched_setaffinity(0, before)


def _whole_runs(quick, vs_lammps, scenes, core, repeat=1):
    from . import kinds
    from . import lammps as lmp
    from .simulate import run

    if vs_lammps and not lmp.available():
        print('LAMMPS is not installed: pip install ".[lammps]"; measuring chainshear alone\n')
        vs_lammps = False
    scenes = scenes or whole_run_scenes(quick)
    if vs_lammps:
        scenes = [(k, s) for k, s in scenes if k.startswith("Fig. 1")]
    print(f"Whole runs from rest to strain 2 (cyclic: 4 strain units), rate 5e-2, dt = 0.005, observables off, "
          f"one core (pinned: {core}); preparation excluded and listed apart"
          + (f"; LAMMPS {lmp.version()} (stock styles, skin 1.0) on the same packing" if vs_lammps else "")
          + (f"; each run {repeat} times{' alternating with LAMMPS' if vs_lammps else ''}: the median run, "
             f"and the range of the side-by-side ratios" if repeat > 1 else ""))
    head = f"  {'scene':32s} {'prep [s]':>9s} {'run [s]':>8s} {'M p-steps/s':>12s} {'rebuilds':>9s}"
    if vs_lammps:
        head += f" {'LAMMPS [s]':>11s} {'LAMMPS M/s':>11s} {'ratio':>6s}"
        if repeat > 1:
            head += f" {'ratio range':>14s}"
    print(head)
    rows = []
    for label, scene in scenes:
        run(kinds.of(scene).warm_up(scene))  # compile (or load) this scene's kernels first
        t0 = time.perf_counter()
        pk = prepare(scene)
        prep = time.perf_counter() - t0
        walls, lwalls = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = run(scene, packing=pk)
            walls.append(time.perf_counter() - t0)
            if vs_lammps:
                t0 = time.perf_counter()
                with lmp.LammpsRun(scene, pk) as lr:
                    lr.shear(every=0)
                lwalls.append(time.perf_counter() - t0)
        wall = float(np.median(walls))
        work = scene.n_particles * res.n_steps / 1e6
        mps = work / wall
        row = {"scene": label, "prep": prep, "run": wall, "mps": mps, "rebuilds": res.n_builds, "steps": res.n_steps,
               "runs": walls}
        line = f"  {label:32s} {prep:9.1f} {wall:8.2f} {mps:12.1f} {res.n_builds:9d}"
        if vs_lammps:
            lw = float(np.median(lwalls))
            lm = work / lw
            pair = [b / a for a, b in zip(walls, lwalls)]
            row.update(lammps=lw, lammps_mps=lm, ratio=mps / lm, lammps_runs=lwalls, ratios=pair)
            line += f" {lw:11.2f} {lm:11.1f} {mps / lm:5.2f}x"
            if repeat > 1:
                line += f" {min(pair):6.2f}-{max(pair):.2f}x"
        print(line)
        rows.append(row)
    print()
    return rows


_SIDE_BY_SIDE = """
import json, os, sys, time
import numpy as np
from chainshear.engine import Packing, kinds, run, scene_from_dict
from chainshear.engine.bench import engine_digest
print(engine_digest(), flush=True)
scene = scene_from_dict(json.load(open(sys.argv[1])))
with np.load(sys.argv[2]) as z:
    pk = Packing.from_arrays({k: z[k] for k in z.files})
run(kinds.of(scene).warm_up(scene))
open(sys.argv[3] + ".ready", "w").close()
while not all(os.path.exists(p + ".ready") for p in sys.argv[4:]):
    time.sleep(0.001)
t = time.perf_counter()
run(scene, packing=pk)
print(time.perf_counter() - t)
"""


#: how far apart (relative) the side-by-side runs of a round may be for its ceiling to count as
#: measured on cores that ran alike (:func:`cores_alike`)
ALIKE = 0.05


def cores_alike(alone, side, tol=ALIKE):
    """Whether a round's ceiling was measured on cores that ran alike: its side-by-side one-thread
    runs ``side`` [s] within ``tol`` of each other, and its lone run ``alone`` [s] no slower than
    the slowest of them (within ``tol``).  On a dedicated host every round is; on a shared VM a
    core slowed for part of a round makes the pair disagree, or the lone run slower than two runs
    sharing the machine (a ceiling above the core count), and such a round's ceiling is not what
    the cores give a threaded run, whose every barrier waits for the slower core
    (docs/measured/threads.md)."""
    return max(side) <= (1.0 + tol) * min(side) and alone <= (1.0 + tol) * max(side)


def engine_digest(where=None):
    """A digest of the engine's source as it is on disk now (every ``.py`` file of this package
    and its subpackages, by path and content): what a fresh process importing
    ``chainshear.engine`` would run.  The bench's side-by-side processes print theirs, so that an
    edit of the tree during a bench (its ceiling then measured on another engine than its
    threaded runs) stops it instead of mixing two engines in one table.  ``where``: another copy
    of the package's directory."""
    import hashlib

    here = where or os.path.dirname(os.path.abspath(__file__))
    files = sorted(os.path.relpath(os.path.join(d, f), here) for d, _, names in os.walk(here) for f in names
                   if f.endswith(".py"))
    h = hashlib.sha256()
    for name in files:  # (the term modules in terms/ too)
        h.update(name.encode() + b"\0")
        with open(os.path.join(here, name), "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]


@contextlib.contextmanager
def _processes(scene, packing, digest=None):
    """A function ``times(k)``: the wall times of ``k`` one-thread whole runs of ``scene`` (from
    ``packing``) started at once in ``k`` fresh processes, each after its own warm-up.
    ``times(1)`` is one such run alone, ``times(2)`` two side by side: their ratio is what the
    machine's cores deliver to independent tasks (the ceiling of threads), measured like with
    like, both in fresh processes.  ``digest``: the engine's source the caller runs
    (:func:`engine_digest`, default: as it is now); a process that imported another raises
    RuntimeError."""
    import json

    with tempfile.TemporaryDirectory(prefix="chainshear-bench-") as tmp:
        sp, pp = os.path.join(tmp, "scene.json"), os.path.join(tmp, "packing.npz")
        with open(sp, "w") as fh:
            json.dump(scene.to_dict(), fh)
        np.savez(pp, **packing.to_arrays())
        env = dict(os.environ, NUMBA_NUM_THREADS="1")
        serial = itertools.count()  # each process its own ready mark

        expected = digest or engine_digest()

        def times(k):
            marks = [os.path.join(tmp, f"p{next(serial)}") for _ in range(k)]
            procs = [subprocess.Popen([sys.executable, "-c", _SIDE_BY_SIDE, sp, pp, m, *marks], stdout=subprocess.PIPE,
                                      text=True, env=env) for m in marks]
            lines = [p.communicate()[0].strip().splitlines() for p in procs]
            for out, p in zip(lines, procs):
                if p.returncode != 0 or len(out) < 2:
                    raise RuntimeError(f"a side-by-side process failed (exit {p.returncode}): {out[-1:]}")
                if out[-2] != expected:
                    raise RuntimeError(f"the engine's source changed during the bench (this process runs {expected}, "
                                       f"a fresh process imported {out[-2]}): its ceiling would be another engine's. "
                                       f"Fix: leave engine/ unchanged until the bench ends, and run it again")
            return [float(out[-1]) for out in lines]

        yield times


def thread_scaling(sizes=(4096, 65536, 262144), strain=2.0, threads=(1, 2), vs_lammps=True, repeat=1, dt=None,
                   rate=0.05, chains=True, chain_free=True):
    """Print (and return) whole runs on 1 and more threads beside the ceiling (as many one-thread
    runs side by side in processes) and LAMMPS on as many MPI ranks, for the Fig. 1 scene without
    a chain and with L = W (a chain of sqrt(N) beads across the sliding plane).  ``dt``: the time
    step (default: the scene's 0.005, except 0.0025 from N = 262144 on, where the sliding plane's
    start-up shock at rate x Ly overlaps disks past the alarm at 0.005).  ``rate``: the shear rate
    (at 5e-2 a 262144-disk box cannot start from rest: its images hit the packing at 51 length
    units per time, faster than a contact can stop a disk; such a scene is ramped up over a strain
    of 0.05, ``protocol.ramp``, and LAMMPS, which has no ramp, is not run on it); ``chains``: the
    L = W scenes; ``chain_free``: the scenes without a chain (either may be left out, not both: an
    invocation of the L = W scenes alone skips the chain-free scenes' LAMMPS rounds, the longest
    part of an invocation at N = 65536)."""
    if not (chains or chain_free):
        raise ValueError("thread_scaling: chains=False and chain_free=False leave no scene to run")
    from . import lammps as lmp
    from .simulate import run

    vs_lammps = vs_lammps and lmp.available()
    top = max(threads)
    digest = engine_digest()  # the source this process imported (an edit later stops the bench)
    print(f"Whole runs from rest to strain {strain}, rate {rate:g}, dt = {dt or '0.005 (0.0025 from N = 262144)'}, "
          f"observables off, on {', '.join(map(str, threads))} "
          f"threads; 'ceiling': {top} one-thread runs side by side in {top} fresh processes, their throughput over "
          f"one such run's alone; 'efficiency': the speed-up on {top} threads over the ceiling"
          + (" (each round's from its own figures; their medians, and in brackets the efficiency's range)"
             if repeat > 1 else "")
          + (f"; LAMMPS {lmp.version()} on 1 and {top} MPI ranks (mpiexec, start-up included), the same packing"
             if vs_lammps else "") + (f"; medians of {repeat} rounds, each of every measurement in turn" if repeat > 1 else "")
          + (f"; 'alike': the rounds whose ceiling was measured on cores that ran alike (the {top} side-by-side runs "
             f"within {100 * ALIKE:.0f} % of each other, and the lone run no slower than the slowest of them), and the "
             f"efficiency's median over those" if repeat > 1 else ""))
    head = f"  {'scene':22s} {'prep [s]':>8s}" + "".join(f" {f'{k} thr [s]':>10s}" for k in threads)
    head += f" {'speed-up':>8s} {'ceiling':>7s} {'effic.':>6s}"
    if vs_lammps:
        head += f" {'LMP 1 [s]':>9s} {f'LMP {top} [s]':>9s} {f'vs LMP {top}':>9s}"
    print(head)
    rows = []
    for n in sizes:
        step = dt or (0.0025 if n >= 262144 else 0.005)
        protocol = Protocol(rate=rate, strain=strain)
        try:
            base = Scene(n_particles=n, protocol=protocol, observables=Observables(sigma_xy=None),
                         numerics=Numerics(dt=step))
        except SceneError as err:
            if err.field != "protocol.ramp":
                raise
            # from rest its disks would pass through each other (engine.stability.check_start):
            # ramped up; LAMMPS (no ramp) is then left out
            protocol = Protocol(rate=rate, strain=strain, ramp=min(0.05, strain / 2))
            base = Scene(n_particles=n, protocol=protocol, observables=Observables(sigma_xy=None),
                         numerics=Numerics(dt=step))
        w = int(round(math.sqrt(n)))
        scenes = [(f"N = {n}, no chain" + (" (ramped)" if protocol.ramp else ""), base)] if chain_free else []
        if chains:
            scenes.append((f"N = {n}, L = W = {w}", base.replace(chains=Chains(count=1, length=w))))
        for label, scene in scenes:
            for k in sorted(set(threads)):
                run(kinds.of(scene).warm_up(scene), threads=k)
            t0 = time.perf_counter()
            pk = prepare(scene, threads=top)
            prep = time.perf_counter() - t0
            # every round measures each figure once, one after the other, so that the VM's drift
            # (its cores' speed moves by tens of percent within minutes) falls on all of them
            # alike; the runs on several threads right after the side-by-side ones, most threads
            # first, so that each figure on several cores starts with those cores busy, as the
            # side-by-side runs do after their processes' start-up (on the 2-core VM of
            # docs/measured/threads.md a 2-thread run right after a 1-thread one took 0.96-1.57 s,
            # right after another 2-thread run 0.96-1.00 s: a core that idled runs slower at first)
            lammps = vs_lammps and not scene.protocol.ramp
            walls = {k: [] for k in threads}
            alone, side, lmp_walls, lmp_error = [], [], {1: [], top: []}, None
            with _processes(scene, pk, digest) as times:
                for _ in range(repeat):
                    side.append(times(top))
                    for k in sorted(threads, reverse=True):
                        t0 = time.perf_counter()
                        run(scene, packing=pk, threads=k)
                        walls[k].append(time.perf_counter() - t0)
                    alone.append(times(1)[0])
                    if lammps and lmp_error is None:
                        try:
                            for r in (top, 1):
                                lmp_walls[r].append(lmp.shear_on_ranks(scene, pk, r))
                        except RuntimeError as err:  # a LAMMPS failure is LAMMPS' figure missing, not the table's
                            lmp_error = str(err)
            # each round's speed-up, ceiling and efficiency from its own figures, then their
            # medians: a figure never divides one round's time by another round's
            med = {k: float(np.median(v)) for k, v in walls.items()}
            speedups = [a / b for a, b in zip(walls[1], walls[top])]
            slowest = [max(d) for d in side]  # a round's side-by-side throughput is its slower run's
            ceilings = [top * c / d for c, d in zip(alone, slowest)]
            per_round = [a / b for a, b in zip(speedups, ceilings)]
            alike = [cores_alike(c, d) for c, d in zip(alone, side)]
            speedup, ceiling, efficiency = (float(np.median(v)) for v in (speedups, ceilings, per_round))
            on_alike = [e for e, ok in zip(per_round, alike) if ok]
            row = {"scene": label, "n": n, "prep": prep, "walls": walls, "alone": alone,
                   "side_by_side": slowest, "side_by_side_each": side, "ceiling": ceiling,
                   "speedup": speedup, "efficiency": efficiency, "efficiency_rounds": per_round, "alike_rounds": alike,
                   "efficiency_alike": float(np.median(on_alike)) if on_alike else None}
            line = f"  {label:22s} {prep:8.1f}" + "".join(f" {med[k]:10.2f}" for k in threads)
            line += f" {speedup:7.2f}x {ceiling:6.2f}x {100 * efficiency:5.0f}%"
            if repeat > 1:
                line += f" ({100 * min(per_round):.0f}-{100 * max(per_round):.0f} %)"
            if vs_lammps and scene.protocol.ramp:
                line += "  LAMMPS: not run (fix deform has no ramped start)"
            elif lmp_error is not None:
                row.update(lammps_error=lmp_error)
                line += f"  LAMMPS: {lmp_error}"
            elif lammps:
                l1, lk = (float(np.median(lmp_walls[r])) for r in (1, top))
                pair = [b / a for a, b in zip(walls[top], lmp_walls[top])]
                ratio = float(np.median(pair))
                row.update(lammps={1: l1, top: lk}, lammps_runs=lmp_walls, vs_lammps=ratio, vs_lammps_rounds=pair)
                line += f" {l1:9.2f} {lk:9.2f} {ratio:8.2f}x"
                if repeat > 1:
                    line += f" ({min(pair):.2f}-{max(pair):.2f}x)"
            if repeat > 1:  # last, so that the LAMMPS columns stay aligned with the header
                line += (f"  alike {len(on_alike)}/{repeat}: {100 * row['efficiency_alike']:.0f}%" if on_alike
                         else f"  alike 0/{repeat}")
            print(line, flush=True)
            rows.append(row)
    print()
    return rows


#: issue 23's targets for ``chainshear bench --threads 1,2``: the two-thread efficiency (the
#: speed-up over the ceiling) from N = 65536 on and below it, and the ratio to LAMMPS on as many
#: MPI ranks; :func:`print_pool` prints them beside the pooled figures
EFFICIENCY_TARGETS = ((65536, 0.90), (0, 0.75))
LAMMPS_TARGET = 2.0


def efficiency_target(n):
    """The efficiency target for a scene of ``n`` particles (:data:`EFFICIENCY_TARGETS`)."""
    return next(t for lo, t in EFFICIENCY_TARGETS if n >= lo)


def pool(invocations):
    """Pool the rounds of several ``chainshear bench --threads`` invocations, scene by scene.
    ``invocations``: one list of rows per invocation, as :func:`thread_scaling` returns them (or
    as ``--save`` wrote them: JSON, the thread counts as strings).  Each round keeps its own
    efficiency, whether its ceiling was measured on alike cores (:func:`cores_alike`) and its
    ratio to LAMMPS at equal cores, so a median over the alike rounds of several invocations is
    a median over rounds, never of medians.  Returns one dict per scene, in first-seen order:
    ``scene``, ``n``, ``invocations``, ``rounds``, ``alike``, and the medians ``efficiency``,
    ``efficiency_alike``, ``vs_lammps``, ``vs_lammps_alike`` (None where no round has one), with
    ``efficiency_range`` and ``vs_lammps_range`` over all rounds."""
    scenes = {}
    for rows in invocations:
        for row in rows:
            p = scenes.setdefault(row["scene"], {"scene": row["scene"], "n": int(row["n"]), "invocations": 0,
                                                 "rounds": []})
            p["invocations"] += 1
            vs = row.get("vs_lammps_rounds") or [None] * len(row["efficiency_rounds"])
            p["rounds"] += list(zip(row["efficiency_rounds"], row["alike_rounds"], vs))

    def median(values):
        return float(np.median(values)) if values else None

    def span(values):
        return (min(values), max(values)) if values else None

    out = []
    for p in scenes.values():
        rounds = p.pop("rounds")
        eff = [e for e, _, _ in rounds]
        eff_alike = [e for e, ok, _ in rounds if ok]
        vs = [v for _, _, v in rounds if v is not None]
        vs_alike = [v for _, ok, v in rounds if ok and v is not None]
        p.update(rounds=len(rounds), alike=len(eff_alike), efficiency=median(eff), efficiency_range=span(eff),
                 efficiency_alike=median(eff_alike), vs_lammps=median(vs), vs_lammps_range=span(vs),
                 vs_lammps_alike=median(vs_alike))
        out.append(p)
    return out


def print_pool(pooled):
    """Print :func:`pool`'s figures, one line per scene, with the targets (:data:`EFFICIENCY_TARGETS`,
    :data:`LAMMPS_TARGET`) and whether the median over the alike rounds meets each."""
    def pct(v):
        return "-" if v is None else f"{100 * v:.0f} %"

    def ratio(v):
        return "-" if v is None else f"{v:.2f}x"

    print(f"  {'scene':22s} {'runs':>4s} {'rounds':>6s} {'efficiency (range)':>22s} {'alike: efficiency':>18s} "
          f"{'target':>6s} {'vs LAMMPS (range)':>22s} {'alike: vs LAMMPS':>17s} {'target':>6s}")
    for p in pooled:
        target = efficiency_target(p["n"])
        lo, hi = p["efficiency_range"]
        eff = f"{pct(p['efficiency'])} ({100 * lo:.0f}-{100 * hi:.0f} %)"
        alike = f"{p['alike']}/{p['rounds']}: {pct(p['efficiency_alike'])}"
        met = "" if p["efficiency_alike"] is None else (" met" if p["efficiency_alike"] >= target else " not met")
        vs = "-"
        if p["vs_lammps"] is not None:
            a, b = p["vs_lammps_range"]
            vs = f"{ratio(p['vs_lammps'])} ({a:.2f}-{b:.2f}x)"
        vmet = "" if p["vs_lammps_alike"] is None else (" met" if p["vs_lammps_alike"] >= LAMMPS_TARGET else " not met")
        print(f"  {p['scene']:22s} {p['invocations']:4d} {p['rounds']:6d} {eff:>22s} {alike + met:>18s} "
              f"{100 * target:5.0f}% {vs:>22s} {ratio(p['vs_lammps_alike']) + vmet:>17s} {LAMMPS_TARGET:5.1f}x")


def main(quick=False, sizes=None, vs_lammps=False, repeat=1):
    whole_runs(quick=quick, vs_lammps=vs_lammps, repeat=repeat)
    if vs_lammps:
        return 0
    print("chainshear engine benchmark, best windows (one core; best of repeats, after a warm-up)\n")
    cold, warm = jit_times()
    print(f"JIT: cold start {cold:.1f} s (empty cache), warm start {warm:.2f} s (cached)\n")
    steps = 1000 if quick else 3000
    fig1 = Scene(n_particles=4096, protocol=Protocol(rate=0.05, strain=4.0),
                 observables=Observables(sigma_xy=None))
    free, _ = _mpss(fig1, steps)
    chain_scene = fig1.replace(chains=Chains(count=1, length=64))
    chained, _ = _mpss(chain_scene, steps)
    print("Fig. 1 scene, N = 4096, rate 5e-2, dt = 0.005:")
    print(f"  no chain              {free:6.1f} M particle-steps/s")
    print(f"  one chain of 64 beads {chained:6.1f} M particle-steps/s\n")

    print("What each effect costs (N = 4096, one 64-bead chain; observables at every = 0.01):")
    pk = prepare(chain_scene)
    steps_per_strain = 1.0 / (0.05 * 0.005)
    t_all = 1.0 / (free * 1e6) * 4096 * steps_per_strain
    print(f"  a whole step without chain (contacts, damping, Lees-Edwards, list)  {t_all:7.3f} s per strain unit")
    for name, sec in _term_costs(chain_scene, pk).items():
        print(f"  {name + ' kernel alone':<35s} {sec * steps_per_strain:7.3f} s  "
              f"({100 * sec * steps_per_strain / t_all:.1f}%)")
    obs = Observables(**{o.name: o.sampling(every=0.01) for o in SHEARED})
    s2 = chain_scene.replace(observables=obs)
    for name in schedule(s2, ShearedPacking(s2, pk))[0]:  # noqa: B007
        c = _observable_cost(s2, pk, name, steps)
        print(f"  + {name:<33s} {c:+7.3f} s  ({100 * c / t_all:.1f}%)")
    print()
    sizes = sizes or ([1024, 4096, 16384] if quick else [1024, 4096, 16384, 65536])
    print("Size scaling (no chain, no observables):")
    ref = None
    for n in sizes:
        s = fig1.replace(n_particles=n)
        m, sim = _mpss(s, max(300, steps * 4096 // max(n, 4096)), repeats=2)
        if n == 4096:
            ref = m
        rel = f"{ref / m:.2f}x the cost of N = 4096" if ref else ""
        print(f"  N = {n:6d}: {m:6.1f} M particle-steps/s  {rel}")
    return 0


if __name__ == "__main__":
    sys.exit(main(quick="--quick" in sys.argv))
