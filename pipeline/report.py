"""The report: every claim of a set of studies, decided from the store, with the figures.

``chainshear report [STUDY.toml ...]`` reads each study's assembled dataset from the store and
writes ``<store>/report.md``: a row per claim (:mod:`pipeline.claims`) with its source, the
paper's words, our numbers (mean ± standard error over n seeds), the test's figure and the
verdict -- supported, contradicted or unresolved -- then the cost of each study and a section
per study with its figures.  With study files, their claims are the ones decided (a claim
edited after the run is decided on the stored data); without, every dataset in the store is
reported with the claims of the study text it was assembled from.  A study whose dataset is
not in the store is listed as not run, never guessed.

A study's ``[report]`` table says how it is shown (:data:`pipeline.study.REPORT_KEYS`):
``section``, ``figures``, and two tables of the accuracy tools -- an accuracy study set beside
the same scenes on fixed seeds (``fixed_seeds_study``) and a time-step ladder completed by a
seed-spread study (``seed_spread_study``) into what an error costs.  Nothing here knows which
studies exist.
"""

import glob
import itertools
import json
import os
import time
import tomllib

import numpy as np
import xarray as xr

from . import analysis as an
from . import claims as cl
from .errors import StudyError
from .states import TaskState


def _open(store, name):
    path = os.path.join(store, f"{name}.nc")
    if not os.path.exists(path):
        return None
    with xr.open_dataset(path) as ds:
        return ds.load()


def _stored_study(ds, name):
    """The study a dataset was assembled from, parsed from its stored text."""
    from .study import parse_study

    text = ds.attrs["study_text"]
    data = tomllib.loads(text)
    for spec in data.get("plot", []):  # written before a figure's "kind" became its "style"
        if isinstance(spec, dict) and "kind" in spec and "style" not in spec:
            spec["style"] = spec.pop("kind")
    return parse_study(data, where=f"{name}.nc (its study text)", text=text,
                       default_name=ds.attrs.get("study_name", name))


def _entries(studies, store):
    """[(name, study or None, dataset or None, problem)] in the order given (else by name)."""
    from .study import load_study

    out = []
    if studies:
        for path in studies:
            st = load_study(path)
            out.append((st.name, st, _open(store, st.name), ""))
        return out
    for path in sorted(glob.glob(os.path.join(store, "*.nc"))):
        name = os.path.basename(path)[:-3]
        if name.endswith("_particles"):
            continue
        ds = _open(store, name)
        if "study_text" not in ds.attrs:
            continue
        try:
            out.append((name, _stored_study(ds, name), ds, ""))
        except StudyError as err:  # a dataset of another version: reported, not guessed
            out.append((name, None, ds, f"its study text no longer reads ({err})"))
    return out


def _particles(store, name):
    return _open(store, f"{name}_particles")


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


VERDICT_MARK = {cl.SUPPORTED: "**supported**", cl.CONTRADICTED: "**contradicted**", cl.UNRESOLVED: "unresolved"}


def _claim_rows(name, verdicts, others=None):
    rows = []
    for k, v in enumerate(verdicts):
        c = v.claim
        test = v.figure if v.tests else v.reason
        row = (f"| {_cell(c.id)} | {_cell(c.source)} | {_cell(c.paper)} | {_cell(c.statement)}: {_cell(v.ours)} "
               f"| {_cell(test)} | {VERDICT_MARK[v.state]} |")
        if others is not None:
            o = others[k] if others else None
            row += (" not run |" if o is None else f" {VERDICT_MARK[o.state]}: {_cell(o.figure if o.tests else o.reason)}"
                    + (" **FLIP**" if {o.state, v.state} == {cl.SUPPORTED, cl.CONTRADICTED} else "") + " |")
        rows.append(row)
    return rows


def _flips(pairs):
    """(supported <-> contradicted flips, other changes) between two stores' verdicts."""
    flips = sum({a.state, b.state} == {cl.SUPPORTED, cl.CONTRADICTED} for a, b in pairs)
    return flips, sum(a.state != b.state for a, b in pairs) - flips


def _cost_row(name, st, ds):
    used = ds.task_status == TaskState.DONE  # an accuracy study's unneeded seeds are not its cost
    wall = float(np.nansum((ds.core_time if "core_time" in ds else ds.wall_time).where(used).values))
    n_cut = int(((ds.cut_from_task != "") & used).sum()) if "cut_from_task" in ds else 0
    tasks = f"{int(used.sum())}" + (f" ({n_cut} cut from longer runs)" if n_cut else "")
    return (f"| {name} | {tasks} | {time_steps(st)} | {wall:.0f} | "
            f"{float(ds.attrs.get('run_elapsed_s', float('nan'))):.0f} s |")


def time_steps(study):
    """The time steps a study's tasks run at, e.g. "0.005, 0.01" ("?" without the study)."""
    if study is None:
        return "?"
    # the sheared packing keeps dt in its numerics, the pulled chain at the top level
    dts = sorted({float(t.scene["numerics"]["dt"] if "numerics" in t.scene else t.scene["dt"]) for t in study.tasks})
    return ", ".join(f"{v:g}" for v in dts)


def _figures(store, st):
    names = st.report.get("figures") or [p.get("name", p.get("style", "lines") + str(k))
                                         for k, p in enumerate(st.plots)]
    files = [f"{st.name}-{n}.png" for n in names]
    return [f"![{f}](figures/{f})" for f in files if os.path.exists(os.path.join(store, "figures", f))]


def _section(store, name, st, ds, verdicts):
    lines = ["", f"## {st.report.get('section') or st.description or name}", "", f"Study `{name}`."]
    notes = [f"- **{v.claim.id}** ({v.state}): {v.claim.note}" for v in verdicts if v.claim.note]
    if notes:
        lines += [""] + notes
    if st.report.get("fixed_seeds_study"):
        fixed = _open(store, st.report["fixed_seeds_study"])
        if fixed is not None and "accuracy_targets" in ds.attrs:
            lines += [""] + accuracy_on_demand(store, name, fixed, ds)
    if st.report.get("seed_spread_study"):
        size = _open(store, st.report["seed_spread_study"])
        if size is not None:
            lines += [""] + ways_to_pay_table(ds, size)
    figs = _figures(store, st)
    return lines + ([""] + figs if figs else [])


def write_report(studies, store, against=None):
    """Write ``<store>/report.md`` from the claims of ``studies`` (study file paths; None: every
    dataset in the store); returns its path.  ``against``: another store holding the same studies
    (other seeds, another version): each claim's verdict there beside this one's, and the flips
    between supported and contradicted counted."""
    entries = _entries(studies, store)
    table, cost, sections, counts = [], [], [], {cl.SUPPORTED: 0, cl.CONTRADICTED: 0, cl.UNRESOLVED: 0}
    pairs = []
    for name, st, ds, problem in entries:
        if ds is None:
            table.append(f"| {name} | | | study {name} not run | | not run |")
            continue
        if st is None:
            table.append(f"| {name} | | | {_cell(problem)} | | not read |")
            continue
        verdicts = cl.evaluate(st.claims, ds, _particles(store, name), st.deterministic) if st.claims else []
        for v in verdicts:
            counts[v.state] += 1
        others = None
        if against is not None:
            other = _open(against, name)
            others = [] if other is None or not st.claims else \
                cl.evaluate(st.claims, other, _particles(against, name), st.deterministic)
            pairs += list(zip(verdicts, others))
        if verdicts:
            table.append(f"| **{name}** |" + " |" * (6 if against is None else 7))
        table += _claim_rows(name, verdicts, others)
        cost.append(_cost_row(name, st, ds))
        sections += _section(store, name, st, ds, verdicts)
    n = sum(counts.values())
    lines = ["# chainshear report", "",
             f"Generated {time.strftime('%Y-%m-%d %H:%M')} from the datasets in `{store}`: {n} claims of "
             f"{len(entries)} studies; {counts[cl.SUPPORTED]} supported, {counts[cl.CONTRADICTED]} contradicted, "
             f"{counts[cl.UNRESOLVED]} unresolved.", "",
             f"Decision rule: {cl.RULE}. Numbers are means ± standard errors over n seeds; a deterministic "
             "model's single run is exact.", ""]
    head = "| claim | source | the paper | ours | test | verdict |"
    if against is not None:
        flips, changes = _flips(pairs)
        lines += [f"Beside each verdict, the same claim decided on `{against}`: {flips} flip(s) between supported and "
                  f"contradicted, {changes} other change(s) (to or from unresolved), of {len(pairs)} claims.", ""]
        head += f" on {_cell(against)} |"
    lines += [head, "|---" * head.count(" |") + "|"] + table
    lines += ["", "## Cost of each study", "", "| study | tasks | time step dt | core-seconds (sum of task wall "
              "times x their threads) | wall time of the last run that computed (from the study's start; with several "
              "studies in one command its runs may have run before) |", "|---|---|---|---|---|"] + cost + sections
    path = os.path.join(store, "report.md")
    from .store import write_text

    write_text("\n".join(lines) + "\n", path)
    return path


# --- the accuracy tools' tables -------------------------------------------------------------


def _points(ds):
    """[(label, {dim: value})] of a dataset's sweep points without the seed."""
    dims = [d for d in ds.task_status.dims if d != "seed"]
    out = []
    for values in itertools.product(*[ds[d].values.tolist() for d in dims]):
        sel = dict(zip(dims, values))
        out.append((", ".join(f"{d} = {v:g}" if isinstance(v, float) else f"{d} = {v}" for d, v in sel.items()), sel))
    return out


def accuracy_on_demand(store, name, fixed, target):
    """Lines of a table: an accuracy study beside the same scenes on fixed seeds, per point the
    seeds, each target quantity's mean and standard error, and the core time of each."""
    acc = json.loads(target.attrs["accuracy_targets"])
    targets = acc["targets"]
    fpk = an.peak(fixed.sigma_xy) if "sigma_xy" in fixed else None  # as the target measures it (no window)
    fq = {} if fpk is None else {"sigma_xy_peak": fpk.value, "sigma_xy_peak_strain": fpk.at}
    head = ["point", "fixed: seeds"] + [f"fixed: {t['variable']} {t['quantity']}" for t in targets] + \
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

    errs, labels = {}, []  # name -> (fixed errors, target errors, allowed) per point, for the figure
    for label, sel in _points(target):
        labels.append(label)
        row = [label, str(int(fixed.sizes.get("seed", 1)))]
        for t in targets:
            tname = f"{t['variable']}_{t['quantity']}"
            if tname in fq:
                sp = an.seed_spread(fq[tname].sel(sel))
                m, e = float(sp["mean"]), float(sp["sem"])
            else:
                m, e = float("nan"), float("nan")
            allowed = t["relative_error"] * abs(m) if "relative_error" in t else t["absolute_error"]
            errs.setdefault(tname, ([], [], []))[0].append(e)
            errs[tname][2].append(allowed)
            row.append(cell(m, e))
        row.append(str(int(target.n_seeds.sel(sel))))
        for t in targets:
            tname = f"{t['variable']}_{t['quantity']}"
            e = float(target[f"{tname}_error"].sel(sel))
            errs[tname][1].append(e)
            row.append(cell(float(target[tname].sel(sel)), e))
        row.append({1: "yes", 0: "no (max_seeds)"}.get(int(target.target_met.sel(sel)), "incomplete"))
        lines.append("| " + " | ".join(row) + " |")
    used = target.task_status == TaskState.DONE
    t_target = float(np.nansum(target.wall_time.where(used).values))
    n_target = int(used.sum())
    n_uniform = int(target.n_seeds.max())
    lines += ["", f"Core time (sum of task wall times, packing preparation excluded): fixed seeds "
              f"{fixed.sizes.get('seed', 1)} per point, {int((fixed.task_status == TaskState.DONE).sum())} runs, "
              f"{float(np.nansum(fixed.wall_time.values)):.0f} s; to the target {n_target} runs, {t_target:.0f} s. "
              f"Fixed seeds that meet the target at every point would need the most any point needed, {n_uniform} "
              f"per point: {n_uniform * len(labels)} runs, ~{n_uniform * len(labels) * t_target / max(n_target, 1):.0f} s."]
    if errs:
        _error_figure(store, name, labels, errs, target.n_seeds.values.ravel(), fixed.sizes.get("seed", 1))
        lines += ["", f"![{name}-accuracy_on_demand.png](figures/{name}-accuracy_on_demand.png)"]
    return lines


def _error_figure(store, name, labels, errs, n_target, n_fixed):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(errs), figsize=(5 * len(errs), 3.8), squeeze=False)
    x = np.arange(len(labels))
    for a, (qname, (fe, te, allowed)) in zip(axes[0], errs.items()):
        a.bar(x - 0.2, fe, 0.4, label=f"{n_fixed} fixed seeds")
        a.bar(x + 0.2, te, 0.4, label="accuracy target")
        a.plot(x, allowed, "k_", ms=30, mew=2, label="target")
        for xi, ti, ni in zip(x, te, n_target):
            a.annotate(f"{int(ni)}", (xi + 0.2, ti), ha="center", va="bottom", fontsize=8)
        a.set_xticks(x, labels, fontsize=7)
        a.set_ylabel(f"standard error of {qname}")
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=8)
    fig.suptitle(f"{name}: achieved error per point, fixed seeds vs an accuracy target (seeds marked)", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.join(store, "figures"), exist_ok=True)
    from .store import save_figure

    save_figure(fig, os.path.join(store, "figures", f"{name}-accuracy_on_demand.png"), dpi=120)
    plt.close(fig)


def ways_to_pay_table(cost, size):
    """Lines of the table of what a relative error of the peak costs: by dt, by seeds, by size."""
    from .accuracy import ways_to_pay

    header, rows = ways_to_pay(cost, size)
    lines = ["What a relative standard error of the L = W peak stress costs in core time, paid by a finer dt "
             "(one run), by seeds at N = 4096, or by seeds at another size (L = W at every size). Cheapest in "
             "bold. Seed counts come from spreads of the seed-spread study's seeds, estimates to about ±35 %.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]
