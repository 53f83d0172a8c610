"""The ``chainshear`` command.

    chainshear run STUDY.toml [...]     compute what is missing, write <out>/<study>.nc and figures
    chainshear status STUDY.toml        done / partial / failed / pending, with the errors; for a
                                        study with an accuracy target, each point's seeds and error;
                                        each claim's verdict on what the store holds
    chainshear validate STUDY.toml      check a study file (every task's scene) and stop
    chainshear plot STUDY.toml          (re)draw the study's figures from its dataset
    chainshear report [STUDY.toml ...]  every claim decided, with the figures (Markdown); no file:
                                        every study in the store
    chainshear bench                    engine speed figures (particle-steps per second)
    chainshear bench --pipeline         parallel efficiency and per-task overhead of the pipeline
    chainshear export STUDY.toml        snapshots of one task as extended XYZ (OVITO)
    chainshear crosscheck STUDY.toml --sel DIM=VALUE ...   one task in chainshear and LAMMPS
    chainshear bench --vs-lammps        whole Fig. 1 runs in both engines, one core, side by side
    chainshear bench --threads 1,2      whole runs on 1 and 2 threads, the 2-process ceiling, LAMMPS on 2 ranks
                                        (--repeat 5: each five times, median and ratio range;
                                        --save F.json: every round kept, with the provenance)
    chainshear bench --pool A.json ...  saved --threads invocations' rounds pooled, against the targets

Exit codes: 0 success, 1 some task failed, 2 bad input (nothing was run or changed),
3 the store is busy.
"""

import argparse
import os
import sys
import textwrap

DEFAULT_STORE = "results"


def _err(msg):
    print(textwrap.fill(msg, width=100, break_long_words=False, break_on_hyphens=False), file=sys.stderr)


def _load(paths, seed_offset=0, resolve_claims=0):
    from .study import load_study

    return [load_study(p, seed_offset=seed_offset, resolve_claims=resolve_claims) for p in paths]


def cmd_run(args):
    from .runner import Cluster, look_ahead
    from .study import check_cost, describe_cost

    studies = _load(args.study, args.seed_offset, args.resolve_claims)  # every study is validated before anything runs
    for st in studies:
        check_cost(st, allow_expensive=args.allow_expensive)
    from .store import Store

    workers = args.workers or (1 if args.scheduler == "sync" else os.cpu_count() or 1)
    store = Store(args.out) if os.path.isdir(args.out) else None
    for st in studies:  # what each study will compute, before any of them runs
        todo = [t for t in st.tasks if store is None or not os.path.exists(store.task_path(t.hash))]
        if todo and st.accuracy is not None:
            from .adaptive import PointState, replay

            done = _store_results(st, store) if store is not None else {}
            points, first = replay(st, done)
            last = [t for p in points if p.state == PointState.RUNNING for t in p.pool if t.hash not in done]
            if last:
                print(f"{st.name}: {len(first)} to {len(last)} task(s) to compute (seeds are added in rounds where "
                      f"a target is not met), estimated {describe_cost(st, workers, first)} at the least, "
                      f"{describe_cost(st, workers, last)} at most")
        elif todo:
            print(f"{st.name}: {len(todo)} of {len(st.tasks)} task(s) to compute, estimated "
                  f"{describe_cost(st, workers, todo)}")
    _announce_compile(studies, store)
    failed = 0
    # with several studies, each one's figures are drawn in a background thread while the next
    # one computes (the driver would otherwise draw them while the workers wait)
    with Cluster(args.scheduler, args.workers) as cluster, \
            _Figures(args.out, background=len(studies) > 1 and not args.no_plot) as figures:
        # every study's first runs go to the cluster now, as one queue in study order: no core
        # waits while a study is assembled and the next one starts (runner.look_ahead)
        look_ahead(studies, args.out, cluster, retry_failed=args.retry_failed, quiet=args.quiet)
        for st in studies:
            failed += _run_one(st, args, cluster, figures)
            failed += figures.print_finished()
        failed += figures.print_finished(wait=True)
    return 1 if failed else 0


class _Figures:
    """The figures of ``chainshear run``'s studies, drawn in one background thread (in study
    order) when ``background``, else by ``run_study`` itself.  Figures use no pyplot state
    (``plotstyles.subplots``), and the thread never touches a netCDF file: HDF5 is not
    thread-safe (a version that let the thread read the study's dataset while the main thread
    wrote the next study's tasks segfaulted in libhdf5 in its first run of the paper, silently:
    the kernel log held the only trace), so the main thread reads the study's datasets into
    memory and hands them over."""

    def __init__(self, store_root, background):
        self.store_root, self.background = store_root, background
        self.pending = []
        self.pool = None

    def __enter__(self):
        if self.background:
            from concurrent.futures import ThreadPoolExecutor

            self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="chainshear-figures")
        return self

    def __exit__(self, *exc):
        if self.pool is not None:
            self.pool.shutdown(wait=True)

    def submit(self, study):
        from .plots import draw_study, load_study_data

        data = load_study_data(study, self.store_root)  # here, in the main thread: see above
        self.pending.append((study, self.pool.submit(draw_study, study, *data, self.store_root)))

    def print_finished(self, wait=False):
        """Print the figures of the studies whose drawing is done, in study order; returns how
        many studies' figures failed."""
        from .plots import FigureError

        failed = 0
        while self.pending and (wait or self.pending[0][1].done()):
            study, fut = self.pending.pop(0)
            try:
                paths, error = fut.result(), None
            except FigureError as err:  # the data are written already; the figures are reported
                paths, error = err.written, str(err)
            for fig in paths:
                print(f"  figure {os.path.relpath(fig)}")
            if error:
                failed += 1
                _err(f"error: {error}")
        return failed


def _announce_compile(studies, store):
    """On a cold numba cache (the first run after an install), say before anything runs that the
    engine is compiled first and about how long that takes: part of the estimate."""
    from chainshear.engine import compiled, scene_from_dict

    if not compiled.cache_is_cold():
        return
    todo = [t for st in studies for t in st.tasks if store is None or not os.path.exists(store.task_path(t.hash))]
    sets = compiled.kernel_sets([scene_from_dict(t.scene) for t in todo])
    if sets:
        processes = min(len(sets), os.cpu_count() or 1)  # the warm-up compiles the sets at once (tasks.warm_up)
        print(f"first run after an install: the engine is compiled for this machine before the tasks start, "
              f"{len(sets)} kernel set(s), about {compiled.compile_seconds(sets, processes=processes):.0f} s more "
              "than the estimate above (numba caches it; later runs load it in under a second)")


def _run_one(st, args, cluster, figures=None):
    """Run one study of ``chainshear run`` and print its outcome; returns how many things failed."""
    from .runner import run_study

    later = figures is not None and figures.background
    summary = run_study(st, args.out, scheduler=args.scheduler, workers=args.workers, quiet=args.quiet,
                        retry_failed=args.retry_failed, plot=not args.no_plot and not later, cluster=cluster)
    if later and st.plots and summary["computed"] + summary["cut"] + summary["skipped"] > 0:
        figures.submit(st)
    if summary["computed"] or summary["cut"] or summary["failed"]:
        cut = f"cut {summary['cut']} from longer runs, " if summary["cut"] else ""
        print(f"{st.name}: computed {summary['computed']}, {cut}reused {summary['skipped']}, "
              f"failed {len(summary['failed'])} of {summary['tasks']} tasks in {summary['elapsed']:.1f} s "
              f"-> {os.path.relpath(summary['dataset'])}")
    if summary.get("accuracy") is not None:
        _print_accuracy(st, summary["accuracy"])
    if summary.get("claims"):
        _print_claims(st, summary["claims"])
    for fig in summary.get("figures", []):
        print(f"  figure {os.path.relpath(fig)}")
    failed = 0
    if summary.get("figure_error"):
        failed += 1
        _err(f"error: {summary['figure_error']}")
    for f in summary["failed"]:
        failed += 1
        where = ", ".join(f"{k}={v}" for k, v in f["coords"].items())
        print(f"  FAILED task {f['hash']} ({where}): {f['error']}", file=sys.stderr)
    return failed


def _print_claims(study, verdicts):
    from .claims import describe

    n = {s: sum(v.state == s for v in verdicts) for s in ("supported", "contradicted", "unresolved")}
    print(f"{study.name}: claims: {n['supported']} supported, {n['contradicted']} contradicted, "
          f"{n['unresolved']} unresolved")
    for line in describe(verdicts):
        print(line)


def _status_claims(study, store, status):
    """Each claim decided on what the store holds now (an accuracy study: as its rounds stand)."""
    from . import claims
    from .adaptive import partial_dataset, replay
    from .convert import assemble
    from .states import Stored, TaskState

    results = _store_results(study, store)
    failed = {h for h, v in status.items() if v == Stored.FAILED}
    if study.accuracy is not None:
        points, _ = replay(study, results, failed)
        ds = partial_dataset(study, points, results, failed)
    else:
        state = {t.hash: TaskState.DONE if t.hash in results else TaskState.FAILED if t.hash in failed
                 else TaskState.MISSING for t in study.tasks}
        ds = assemble(study, results, state, {})
    particles = None
    path = store.study_path(study.name, particles=True)
    if os.path.exists(path):  # the per-particle data as last assembled (fraction_near claims)
        import xarray as xr

        with xr.open_dataset(path) as p:
            particles = p.load()
    _print_claims(study, claims.evaluate(study.claims, ds, particles, study.deterministic))


def _print_accuracy(study, points):
    from .adaptive import PointState, describe

    met = sum(1 for p in points if p.state == PointState.MET)
    if study.accuracy.targets:
        print(f"{study.name}: accuracy targets met at {met} of {len(points)} point(s)")
    for line in describe(points, study.accuracy.targets):
        print(line)


def cmd_status(args):
    from .runner import study_status
    from .states import Stored
    from .store import Store

    rc = 0
    for st in _load(args.study, args.seed_offset, args.resolve_claims):
        store = Store(args.out)
        status = study_status(st, store)
        counts = {k.value: sum(1 for v in status.values() if v == k) for k in Stored}
        busy = " (a run is in progress on this store)" if store.is_locked() else ""
        print(f"{st.name}: {counts['done']} done, {counts['partial']} partial (checkpointed), "
              f"{counts['failed']} failed, {counts['pending']} pending of {len(st.tasks)}{busy}")
        if st.accuracy is not None:
            _status_accuracy(st, store, status)
        if st.claims:
            _status_claims(st, store, status)
        for t in st.tasks:
            if status[t.hash] == Stored.FAILED:
                rec = store.failure(t.hash) or {}
                where = ", ".join(f"{k}={v}" for k, v in t.coords.items())
                print(f"  failed {t.hash} ({where}): {rec.get('error', '?')}")
        if counts["failed"]:
            rc = 1
    return rc


def _store_results(study, store):
    """{task hash: dataset} of the study's tasks the store holds (read only: nothing is moved)."""
    out = {}
    for t in study.tasks:
        if os.path.exists(store.task_path(t.hash)):
            ds = store.load_task(t.hash)
            if ds is not None:
                out[t.hash] = ds
    return out


def _status_accuracy(study, store, status):
    """Per point: seeds done, current error and target, replayed from what the store holds."""
    from .adaptive import PointState, describe, planned_tasks, replay
    from .states import Stored

    failed = {h for h, v in status.items() if v == Stored.FAILED}
    points, todo = replay(study, _store_results(study, store), failed)
    planned = planned_tasks(points)
    met = sum(p.state == PointState.MET for p in points)
    print(f"  accuracy targets: met at {met} of {len(points)} point(s); the rounds so far asked for {len(planned)} "
          f"of the {len(study.tasks)} seed tasks up to max_seeds, {len(todo)} of them still to run")
    for line in describe(points, study.accuracy.targets):
        print(line)


def cmd_validate(args):
    from .study import check_cost, describe_cost

    studies = _load(args.study, args.seed_offset, args.resolve_claims)
    for st in studies:
        check_cost(st, allow_expensive=args.allow_expensive)
    for st in studies:
        dims = " x ".join(f"{d}[{len(v)}]" for d, v in st.dims) or "a single scene"
        workers = os.cpu_count() or 1
        if st.accuracy is not None:
            a = st.accuracy
            first = [t for t in st.tasks if t.coords["seed"] in set(dict(st.dims)["seed"][:a.min_seeds])]
            until = [f"{t.name}: {t.goal}" for t in a.targets] + (["every claim is resolved"] if a.resolve_claims else [])
            print(f"{st.name}: OK, {len(first)} to {len(st.tasks)} task(s) over {dims} ({a.min_seeds} to {a.max_seeds} "
                  f"seeds per point, added in rounds until {', '.join(until)}); "
                  f"estimated {describe_cost(st, workers, first)} at the least, {describe_cost(st, workers)} at most")
        else:
            print(f"{st.name}: OK, {len(st.tasks)} task(s) over {dims}; estimated {describe_cost(st, workers)}")
        if st.claims:
            print(f"  {len(st.claims)} claim(s): " + "; ".join(c.id for c in st.claims))
    return 0


def cmd_plot(args):
    from .plots import FigureError, plot_study

    rc = 0
    for st in _load(args.study):
        try:
            figs = plot_study(st, args.out)
        except FigureError as err:
            figs = err.written
            _err(f"error: {err}")
            rc = 1
        for fig in figs:
            print(os.path.relpath(fig))
    return rc


def cmd_report(args):
    from .report import write_report

    path = write_report(args.study or None, args.out, against=args.against)
    print(os.path.relpath(path))
    return 0


def _parse_sel(items):
    from .study import StudyError

    sel = {}
    for item in items:
        if "=" not in item:
            raise StudyError(f"--sel {item!r}: expected DIM=VALUE. Fix: e.g. --sel seed=0")
        k, v = item.split("=", 1)
        try:
            sel[k] = int(v) if k == "case" else float(v)
        except ValueError:
            sel[k] = v
    return sel


def cmd_crosscheck(args):
    from .crosscheck import crosscheck

    (st,) = _load([args.study])
    crosscheck(st, _parse_sel(args.sel), args.out, tol=args.tol, seeds=args.seeds)
    return 0


def cmd_export(args):
    """Snapshots of one task as extended XYZ frames (OVITO opens them)."""
    import numpy as np
    import xarray as xr

    from chainshear.engine.interop import write_extxyz
    from chainshear.engine.space import wrapped_offset

    from .study import StudyError

    (st,) = _load([args.study])
    path = os.path.join(args.out, f"{st.name}_particles.nc")
    if not os.path.exists(path):
        raise StudyError(f"{path}: no snapshots. Fix: add snapshot = {{ every = ... }} to [scene.observables] "
                         "and run the study")
    sel = _parse_sel(args.sel)
    with xr.open_dataset(path) as ds:
        p = ds.load()
    for d, _ in st.dims:
        if d in sel:
            p = p.sel({d: sel[d]})
        elif p.sizes.get(d, 1) == 1:
            p = p.isel({d: 0})
        else:
            raise StudyError(f"--sel: the study has {p.sizes[d]} values of {d}. Fix: choose one, e.g. "
                             f"--sel {d}={p[d].values[0]}")
    dim = [d for d in p.dims if d.startswith("snapshot_")][0]
    target = args.file or f"{st.name}.xyz"
    if os.path.exists(target):
        os.unlink(target)
    box = (float(p.box_x), float(p.box_y))
    for k in range(p.sizes[dim]):
        frame = p.isel({dim: k})
        pos = np.c_[frame.x.values, frame.y.values]
        vel = np.c_[frame.vx.values, frame.vy.values]
        # the Lees-Edwards offset of the frame (signed strain for cyclic runs) as the cell's second
        # vector, so that OVITO and ASE see the sheared periodic images
        signed = float(frame[f"{dim}_strain"].values) if f"{dim}_strain" in frame.coords else float(frame[dim].values)
        offset = wrapped_offset(signed, box[0], box[1])
        write_extxyz(target, pos, frame.radius.values, box, offset=offset, vel=vel, chain=frame.chain_id.values,
                     info={"strain": signed, "offset": offset})
    print(f"{target}: {p.sizes[dim]} frames")
    return 0


#: what ``chainshear bench --threads ... --save`` writes (JSON); ``--pool`` reads it
BENCH_FORMAT = "chainshear bench --threads, 1"


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown"


def _save_bench(path, rows, commit):
    """The rows of ``bench --threads`` with their provenance, as JSON, written atomically;
    ``commit``: the tree's when the bench started (:func:`pipeline.runner._git_commit`), the
    code its runs imported, not the tree's at the end."""
    import json

    from .runner import stamp
    from .store import atomic_create

    doc = {"format": BENCH_FORMAT, **stamp(commit), "cpu": _cpu_model(), "cpus": os.cpu_count(),
           "argv": sys.argv[1:], "rows": rows}

    def write(tmp):
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=1)

    # a new file only: another bench may have saved under this name since this one began (its
    # name was checked free then); its rounds are then kept beside it, never over it
    stem, ext = os.path.splitext(path)
    for k in range(1, 1000):
        where = path if k == 1 else f"{stem}-{k}{ext}"
        try:
            atomic_create(where, write)
            return where
        except FileExistsError:
            continue
    raise FileExistsError(f"{path}: it and {stem}-2{ext} ... {stem}-999{ext} all exist")


def _bench_pool(paths):
    """``bench --pool A.json B.json ...``: the rounds of saved ``bench --threads`` invocations,
    pooled scene by scene (:func:`chainshear.engine.bench.pool`)."""
    import json

    from chainshear.engine.bench import pool, print_pool

    docs = []
    for path in paths:
        with open(path) as fh:
            try:
                doc = json.load(fh)
            except ValueError as err:
                _err(f"error: --pool {path}: not JSON ({err}). Fix: give files written by bench --threads --save")
                return 2
        if not isinstance(doc, dict) or doc.get("format") != BENCH_FORMAT:
            _err(f"error: --pool {path}: not a saved bench (format {doc.get('format') if isinstance(doc, dict) else None!r}, "
                 f"expected {BENCH_FORMAT!r}). Fix: give files written by bench --threads --save")
            return 2
        docs.append(doc)
    for path, doc in zip(paths, docs):
        commit = doc["git_commit"][:12] + ("+dirty" if doc["git_commit"].endswith("+dirty") else "")
        print(f"  {path}: {doc['created']}, commit {commit}, {doc['host']} ({doc['cpu']}, "
              f"{doc['cpus']} CPUs): {' '.join(doc['argv'])}")
    commits = sorted({d["git_commit"] for d in docs})
    if len(commits) > 1:
        print(f"  (the files come from {len(commits)} commits: their rounds are pooled as given; pool only "
              f"invocations of one engine to compare it with the targets)")
    print("Pooled rounds: each round's efficiency and ratio to LAMMPS at equal cores; 'alike': the rounds whose "
          "ceiling was measured on alike cores, and the median over those, against the target")
    print_pool(pool([d["rows"] for d in docs]))
    return 0


def cmd_bench(args):
    if args.pool:
        if args.threads or args.save:
            _err(f"error: --pool pools saved files and runs nothing, so --threads/--save would be ignored. "
                 f"Fix: run the bench first (--threads ... --save F.json), then pool: --pool {' '.join(args.pool)} F.json")
            return 2
        return _bench_pool(args.pool)
    if args.no_chain and args.chain_only:
        _err("error: --no-chain with --chain-only leaves no scene. Fix: give one of them, or neither for both scenes")
        return 2
    if args.save and not args.threads:
        _err(f"error: --save {args.save}: only bench --threads saves its rounds. Fix: add --threads 1,2")
        return 2
    if args.save and os.path.exists(args.save):
        _err(f"error: --save {args.save}: the file exists. Fix: give a new file name (a saved bench is never "
             f"overwritten)")
        return 2
    if args.pipeline:
        from .bench import main as pipeline_bench

        return pipeline_bench()
    from chainshear.engine.bench import main as bench_main, thread_scaling

    if args.threads:
        try:
            counts = tuple(int(k) for k in args.threads.split(","))
        except ValueError:
            print(f"--threads {args.threads!r}: give counts separated by commas, e.g. --threads 1,2", file=sys.stderr)
            return 2
        if 1 not in counts or min(counts) < 1:
            print(f"--threads {args.threads!r}: include 1 (the speed-ups are over one thread)", file=sys.stderr)
            return 2
        from .runner import _git_commit

        commit = _git_commit()  # before the runs: the code they import
        try:
            rows = thread_scaling(sizes=tuple(args.sizes or ((4096, 16384) if args.quick else (4096, 65536, 262144))),
                                  strain=args.strain or (0.5 if args.quick else 2.0), threads=counts,
                                  repeat=args.repeat, dt=args.dt, rate=args.rate, chains=not args.no_chain,
                                  chain_free=not args.chain_only)
        except RuntimeError as err:  # a changed engine or a failed side-by-side process: nothing is saved
            _err(f"error: {err}" + (f" (nothing saved to {args.save})" if args.save else ""))
            return 1
        if args.save:
            where = _save_bench(args.save, rows, commit)
            if where != args.save:
                print(f"{args.save} appeared during the bench (another one saved there): kept as it was")
            print(f"saved: {where} (pool it with others: chainshear bench --pool {where} ...)")
        return 0
    return bench_main(quick=args.quick, sizes=args.sizes, vs_lammps=args.vs_lammps, repeat=args.repeat)


def _parser():
    """The argument parser of every subcommand (the tools' in :func:`_tool_parsers`)."""
    p = argparse.ArgumentParser(prog="chainshear", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--out", default=DEFAULT_STORE, help="results store directory (default: ./results)")
    seeds = argparse.ArgumentParser(add_help=False)
    seeds.add_argument("--seed-offset", type=int, default=0, metavar="K",
                       help="add K to every seed the studies name (repeat them on unused seeds; use its own --out)")
    seeds.add_argument("--resolve-claims", type=int, default=0, metavar="MAX",
                       help="give unresolved claims more seeds in rounds, from the studies' own seeds up to MAX")

    r = sub.add_parser("run", parents=[common, seeds], help="run studies (computes only what is missing)")
    r.add_argument("study", nargs="+")
    r.add_argument("--scheduler", default="local",
                   help='"local" (default: a process per core), "threads", "sync", or a dask scheduler address')
    r.add_argument("--workers", type=int, default=None, help="local workers (default: one per core)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--retry-failed", action="store_true", help="rerun tasks that failed before")
    r.add_argument("--no-plot", action="store_true", help="do not draw the study's figures")
    r.add_argument("--allow-expensive", action="store_true",
                   help="run a study even when its estimated cost exceeds 30 core-days (or 7 for one task)")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("status", parents=[common, seeds], help="what a store holds of a study")
    s.add_argument("study", nargs="+")
    s.set_defaults(func=cmd_status)

    v = sub.add_parser("validate", parents=[seeds], help="check study files without running anything, and estimate their cost")
    v.add_argument("study", nargs="+")
    v.add_argument("--allow-expensive", action="store_true", help="do not refuse a study for its estimated cost")
    v.set_defaults(func=cmd_validate)

    pl = sub.add_parser("plot", parents=[common], help="draw a study's figures from its dataset")
    pl.add_argument("study", nargs="+")
    pl.set_defaults(func=cmd_plot)

    rep = sub.add_parser("report", parents=[common],
                         help="decide the studies' claims from the store and write <out>/report.md")
    rep.add_argument("study", nargs="*")
    rep.add_argument("--against", default=None, metavar="STORE",
                     help="decide the same claims on another store too (other seeds: --seed-offset) and count flips")
    rep.set_defaults(func=cmd_report)
    _tool_parsers(sub, common)
    return p


def _tool_parsers(sub, common):
    """export, bench and crosscheck."""
    e = sub.add_parser("export", parents=[common], help="snapshots of one task as extended XYZ (for OVITO)")
    e.add_argument("study")
    e.add_argument("--sel", nargs="*", default=[], help="DIM=VALUE for each sweep dimension, e.g. seed=0")
    e.add_argument("--file", default=None, help="output file (default: <study>.xyz)")
    e.set_defaults(func=cmd_export)

    b = sub.add_parser("bench", help="print engine speed figures")
    b.add_argument("--quick", action="store_true", help="fewer steps and sizes")
    b.add_argument("--sizes", type=int, nargs="*", default=None, help="system sizes N")
    b.add_argument("--pipeline", action="store_true",
                   help="instead: parallel efficiency and overhead of the pipeline (8 tasks of ~10 s)")
    b.add_argument("--vs-lammps", action="store_true",
                   help="whole runs of the Fig. 1 scenes in chainshear and LAMMPS, one core, side by side")
    b.add_argument("--repeat", type=int, default=1,
                   help="each whole run this many times (alternating with LAMMPS'): median run and ratio range")
    b.add_argument("--threads", default=None,
                   help="instead: whole runs on these thread counts (e.g. 1,2) beside the ceiling of as many "
                        "one-thread processes and LAMMPS on as many MPI ranks (default sizes 4096, 65536, 262144)")
    b.add_argument("--strain", type=float, default=None, help="with --threads: the runs' final strain (default 2)")
    b.add_argument("--dt", type=float, default=None,
                   help="with --threads: the time step (default 0.005, 0.0025 from N = 262144 on)")
    b.add_argument("--rate", type=float, default=0.05, help="with --threads: the shear rate (default 5e-2)")
    b.add_argument("--no-chain", action="store_true", help="with --threads: the chain-free scenes only")
    b.add_argument("--chain-only", action="store_true",
                   help="with --threads: the L = W scenes only (skips the chain-free scenes' LAMMPS rounds)")
    b.add_argument("--save", default=None, metavar="FILE.json",
                   help="with --threads: also write every round's figures and the provenance to this new file")
    b.add_argument("--pool", nargs="+", default=None, metavar="FILE.json",
                   help="instead: pool the rounds of saved --threads invocations, scene by scene, against the targets")
    b.set_defaults(func=cmd_bench)

    c = sub.add_parser("crosscheck", parents=[common],
                       help="one task of a study in chainshear and in LAMMPS, from the same packing")
    c.add_argument("study")
    c.add_argument("--sel", nargs="*", default=[], help="DIM=VALUE for each sweep dimension, e.g. chain_length=64")
    c.add_argument("--tol", type=float, default=0.02,
                   help="agreement: |difference| <= tol x max|sigma| (default 0.02)")
    c.add_argument("--seeds", type=int, default=0,
                   help="also compare seed-averaged peak and plateau over seeds 0..N-1 (seed need not be selected)")
    c.set_defaults(func=cmd_crosscheck)


def main(argv=None):
    args = _parser().parse_args(argv)
    from chainshear.engine import InstabilityError, SceneError

    from .store import StoreBusy
    from .study import StudyError

    try:
        return args.func(args)
    except (StudyError, SceneError) as err:
        _err(f"error: {err}")
        return 2
    except StoreBusy as err:
        _err(f"error: {err}")
        return 3
    except InstabilityError as err:
        _err(f"error: {err}")
        return 1
    except FileNotFoundError as err:
        _err(f"error: {err.filename}: no such file. Fix: check the path")
        return 2
    except KeyboardInterrupt:
        _err("interrupted: completed tasks are saved; run the same command again to resume")
        return 130


if __name__ == "__main__":
    sys.exit(main())
