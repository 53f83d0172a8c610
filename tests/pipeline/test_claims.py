"""Claims as data (pipeline/claims.py): validated before anything runs, decided from seed means and
standard errors on synthetic datasets with known answers, resolved by seeds in rounds that replay
to the same verdicts after a kill."""

import math
import os
import signal

import numpy as np
import pytest
import xarray as xr

from chainshear.pipeline import StudyError, load_study, run_study
from chainshear.pipeline import claims as cl
from chainshear.pipeline.adaptive import replay
from tests.pipeline.conftest import cli, write_study
from tests.pipeline.test_runner import _start, _wait_for

STUDY = """
name = "c"
[scene]
n_particles = 64
[scene.chains]
length = 6
[scene.protocol]
rate = 0.2
strain = 0.6
[scene.observables]
sigma_xy = {{ every = 0.05 }}
f_perp = {{ every = 0.05 }}
[sweep]
chain_stiffness = [5.0, 10.0, 20.0]
seed = [0, 1, 2]
{claims}
"""

GREATER = """
[[claim]]
id = "soft_higher"
paper = "softer chains peak higher"
source = "Fig. 4(a)"
relation = "greater"
quantity = "peak"
variable = "sigma_xy"
of = { chain_stiffness = 5.0 }
than = { chain_stiffness = 20.0 }
"""


def _ctx(dims=(("chain_stiffness", (5.0, 10.0, 20.0)), ("seed", (0, 1, 2, 3)))):
    return cl.Context(where="s.toml", dims=tuple(dims), variables={"sigma_xy": ("scalar", "force/length"),
                                                                   "f_perp": ("scalar", "1")},
                      sample_units="1", extents=(({}, 3.0),))


def _claims(text_or_dict, ctx=None):
    import tomllib

    raw = tomllib.loads(text_or_dict)["claim"] if isinstance(text_or_dict, str) else text_or_dict
    return cl.parse(raw, ctx or _ctx())


def _dataset(peaks, shared_packings=False, status=None, dims=("chain_stiffness", "seed")):
    """A study dataset whose sigma_xy peaks at the given values: peaks[k][s] for stiffness k, seed s."""
    peaks = np.asarray(peaks, dtype=float)
    ks, n = [5.0, 10.0, 20.0][:peaks.shape[0]], peaks.shape[1]
    shape = np.array([0.2, 1.0, 0.5])  # sigma_xy(strain) / peak
    sig = peaks[..., None] * shape
    st = np.ones(peaks.shape, dtype=np.int8) if status is None else np.asarray(status, dtype=np.int8)
    pk = np.array([[f"p{s}" if shared_packings else f"p{k}-{s}" for s in range(n)] for k in range(len(ks))])
    return xr.Dataset({"sigma_xy": (dims + ("strain",), sig), "task_status": (dims, st),
                       "packing_hash": (dims, pk)},
                      coords={"chain_stiffness": ks, "seed": list(range(n)), "strain": [0.0, 0.5, 1.0]})


def _task_ds(v):
    """One task's dataset whose sigma_xy peaks at ``v``."""
    return xr.Dataset({"sigma_xy": ("strain", [0.5 * v, v, 0.5 * v])}, coords={"strain": [0.0, 0.2, 0.4]})


def _verdict(claim_text, ds, deterministic=False):
    (c,) = _claims(claim_text)
    return cl.evaluate([c], ds, deterministic=deterministic)[0]


def _claim(relation="greater", of="{ chain_stiffness = 5.0 }", than="{ chain_stiffness = 20.0 }", extra=""):
    return (f'[[claim]]\nid = "x"\npaper = "p"\nsource = "s"\nrelation = "{relation}"\nquantity = "peak"\n'
            f'variable = "sigma_xy"\nof = {of}\n' + (f"than = {than}\n" if than else "") + extra)


# --- the decision rule on synthetic datasets with known answers -------------------------------

def test_greater_clearly_true_clearly_false_and_within_noise():
    noise = [0.0, 0.1, -0.1]
    assert _verdict(_claim(), _dataset([[6 + e for e in noise], [5, 5, 5], [4 + e for e in noise]])).state == \
        cl.SUPPORTED
    assert _verdict(_claim(), _dataset([[4 + e for e in noise], [5, 5, 5], [6 + e for e in noise]])).state == \
        cl.CONTRADICTED
    v = _verdict(_claim(), _dataset([[5.1, 4.0, 6.0], [5, 5, 5], [5.0, 6.1, 3.9]]))
    assert v.state == cl.UNRESOLVED and not v.reason
    assert math.isfinite(v.seeds_factor) and v.seeds_factor > 1  # more seeds could decide it


def test_the_standard_error_is_the_seed_spread_over_root_n_and_unpaired_errors_add_in_quadrature():
    a, b = [6.0, 6.3, 5.7], [4.0, 4.4, 3.6]
    v = _verdict(_claim(), _dataset([a, [5, 5, 5], b]))
    (t,) = v.tests
    se = math.hypot(np.std(a, ddof=1) / math.sqrt(3), np.std(b, ddof=1) / math.sqrt(3))
    assert t.estimate == pytest.approx(2.0) and t.error == pytest.approx(se) and not t.paired
    assert v.samples[0].error == pytest.approx(np.std(a, ddof=1) / math.sqrt(3))


def test_the_decision_at_its_edge_two_standard_errors():
    """Difference exactly 2 SE: unresolved; a hair above: supported; a hair below -2 SE: contradicted."""
    b = [4.0, 4.0, 4.0]
    a0 = np.array([-1.0, 0.0, 1.0])
    se = np.std(a0, ddof=1) / math.sqrt(3)

    def state(shift):
        return _verdict(_claim(), _dataset([list(4.0 + shift + a0), [5, 5, 5], b])).state

    assert state(2 * se) == cl.UNRESOLVED
    assert state(2 * se * (1 + 1e-9)) == cl.SUPPORTED
    assert state(-2 * se * (1 + 1e-9)) == cl.CONTRADICTED
    assert state(-2 * se) == cl.UNRESOLVED
    # a stated confidence moves the edge
    c = _verdict(_claim(extra="confidence = 1.0\n"), _dataset([list(4.0 + 1.5 * se + a0), [5, 5, 5], b]))
    assert c.state == cl.SUPPORTED


def test_pairing_by_shared_packings_removes_the_common_seed_noise():
    """Seed noise shared by both selections (the same packings): the paired difference is exact,
    the unpaired one drowns in the spread."""
    common = np.array([3.0, -3.0, 0.5])
    ds_paired = _dataset([list(10 + common + 0.2), [5, 5, 5], list(10 + common)], shared_packings=True)
    ds_apart = _dataset([list(10 + common + 0.2), [5, 5, 5], list(10 + common)], shared_packings=False)
    vp, vu = _verdict(_claim(), ds_paired), _verdict(_claim(), ds_apart)
    assert vp.tests[0].paired and vp.tests[0].error == pytest.approx(0.0, abs=1e-12)
    assert vp.state == cl.SUPPORTED
    assert not vu.tests[0].paired and vu.state == cl.UNRESOLVED
    # paired: the standard error of the per-seed differences, whatever their common part
    d = np.array([0.3, 0.0, 0.6])
    vd = _verdict(_claim(), _dataset([list(10 + common + d), [5, 5, 5], list(10 + common)], shared_packings=True))
    assert vd.tests[0].error == pytest.approx(np.std(d, ddof=1) / math.sqrt(3))


def test_zero_variance_decides_and_one_seed_does_not():
    assert _verdict(_claim(), _dataset([[6, 6, 6], [5, 5, 5], [4, 4, 4]])).state == cl.SUPPORTED
    assert _verdict(_claim(), _dataset([[4, 4, 4], [5, 5, 5], [4, 4, 4]])).state == cl.UNRESOLVED  # exactly equal
    one = _dataset([[6.0], [5.0], [4.0]])
    v = _verdict(_claim(), one)
    assert v.state == cl.UNRESOLVED and "one seed" in v.reason and v.seeds_factor == math.inf
    # a model that draws no random number: its single run is exact
    assert _verdict(_claim(), one, deterministic=True).state == cl.SUPPORTED


def test_a_failed_task_leaves_the_claim_unresolved_and_says_so():
    ds = _dataset([[6, 6.1, 5.9], [5, 5, 5], [4, 4.1, 3.9]], status=[[1, -1, 1], [1, 1, 1], [1, 1, 1]])
    v = _verdict(_claim(), ds)
    assert v.state == cl.UNRESOLVED and "1 seed(s) have no value" in v.reason
    assert v.seeds_factor == 0.0  # more seeds cannot mend a failure
    # seeds that were not needed (an accuracy study's) are simply not part of the selection
    ds2 = _dataset([[6, 6.1, 5.9], [5, 5, 5], [4, 4.1, 3.9]], status=[[1, 1, 2], [1, 1, 1], [1, 1, 2]])
    v2 = _verdict(_claim(), ds2)
    assert v2.samples[0].n == 2 and v2.state == cl.SUPPORTED


def test_less_with_a_margin_and_a_number_to_compare_with():
    ds = _dataset([[6, 6.1, 5.9], [5, 5, 5], [4, 4.1, 3.9]])
    assert _verdict(_claim("less", than="{ chain_stiffness = 5.0 }", of="{ chain_stiffness = 20.0 }"), ds).state == \
        cl.SUPPORTED
    assert _verdict(_claim("less", than="{ chain_stiffness = 5.0 }", of="{ chain_stiffness = 20.0 }",
                           extra="margin = 3.0\n"), ds).state == cl.CONTRADICTED  # not less by 3
    assert _verdict(_claim(than="5.0"), ds).state == cl.SUPPORTED    # 6 > 5
    assert _verdict(_claim(than="7.0"), ds).state == cl.CONTRADICTED


def test_equal_is_an_equivalence_test_inside_outside_or_straddling_the_tolerance():
    def state(a, tol):
        return _verdict(_claim("equal", extra=f"tolerance = {tol}\n"), _dataset([a, [5, 5, 5], [4.0, 4.1, 3.9]])).state

    assert state([4.05, 4.15, 3.95], 0.5) == cl.SUPPORTED      # the whole interval inside +-0.5
    assert state([6.0, 6.1, 5.9], 0.5) == cl.CONTRADICTED      # wholly outside
    assert state([4.6, 3.9, 5.1], 0.5) == cl.UNRESOLVED        # straddles the edge
    assert state([4.05, 4.15, 3.95], 0.01) == cl.UNRESOLVED    # a tolerance finer than the noise


def test_ratio_near_a_value_with_its_error_propagated():
    ds = _dataset([[8.0, 8.2, 7.8], [5, 5, 5], [4.0, 4.1, 3.9]])
    v = _verdict(_claim("ratio", extra="value = 2.0\ntolerance = 0.3\n"), ds)
    assert v.state == cl.SUPPORTED and v.tests[0].estimate == pytest.approx(2.0)
    sa, sb = np.std([8.0, 8.2, 7.8], ddof=1) / math.sqrt(3), np.std([4.0, 4.1, 3.9], ddof=1) / math.sqrt(3)
    assert v.tests[0].error == pytest.approx(2.0 * math.hypot(sa / 8.0, sb / 4.0))
    assert _verdict(_claim("ratio", extra="value = 3.0\ntolerance = 0.3\n"), ds).state == cl.CONTRADICTED


def test_a_baseline_is_subtracted_from_both_sides_of_a_ratio():
    """The excess over a baseline: (6 - 2) / (4 - 2) = 2, where the plain ratio is 1.5."""
    ds = _dataset([[6.0, 6.01, 5.99], [2.0, 2.01, 1.99], [4.0, 4.01, 3.99]])
    text = _claim("ratio", extra="value = 2.0\ntolerance = 0.1\nbaseline = { chain_stiffness = 10.0 }\n")
    v = _verdict(text, ds)
    assert v.tests[0].estimate == pytest.approx(2.0) and v.state == cl.SUPPORTED
    assert _verdict(_claim("ratio", extra="value = 2.0\ntolerance = 0.1\n"), ds).state == cl.CONTRADICTED


def test_monotone_decides_every_neighbouring_pair():
    along = _claim("monotone", of="{}", than=None, extra='along = "chain_stiffness"\ndirection = "decreasing"\n')
    down = _dataset([[6, 6.1, 5.9], [5, 5.1, 4.9], [4, 4.1, 3.9]])
    v = _verdict(along, down)
    assert v.state == cl.SUPPORTED and len(v.tests) == 2
    assert _verdict(along, _dataset([[6, 6.1, 5.9], [7, 7.1, 6.9], [4, 4.1, 3.9]])).state == cl.CONTRADICTED
    noisy = _dataset([[6, 6.1, 5.9], [5.5, 6.5, 4.5], [4, 4.1, 3.9]])
    assert _verdict(along, noisy).state == cl.UNRESOLVED
    up = along.replace("decreasing", "increasing")
    assert _verdict(up, down).state == cl.CONTRADICTED


def test_argmax_compares_the_value_there_with_every_other():
    text = _claim("argmax", of="{}", than=None, extra='along = "chain_stiffness"\nmaximum_at = 10.0\n')
    assert _verdict(text, _dataset([[5, 5.1, 4.9], [7, 7.1, 6.9], [4, 4.1, 3.9]])).state == cl.SUPPORTED
    v = _verdict(text, _dataset([[8, 8.1, 7.9], [7, 7.1, 6.9], [4, 4.1, 3.9]]))
    assert v.state == cl.CONTRADICTED and len(v.tests) == 2
    assert _verdict(text, _dataset([[6.9, 7.2, 7.0], [7, 7.1, 6.9], [4, 4.1, 3.9]])).state == cl.UNRESOLVED


def test_a_claim_in_the_dataset_carries_its_verdict_figure_and_units():
    (c,) = _claims(_claim())
    v = cl.evaluate([c], _dataset([[6, 6.1, 5.9], [5, 5, 5], [4, 4.1, 3.9]]))
    out = cl.dataset_variables(v)
    assert out["claim_verdict"][1].tolist() == [1] and out["claim_estimate"][1][0] == pytest.approx(2.0)
    assert out["claim_units"][1].tolist() == ["force/length"]
    assert out["claim_verdict"][2]["flag_meanings"] == "contradicted unresolved supported"


# --- claims as data: what a claim table may say, and what is refused --------------------------

def test_than_and_baseline_inherit_the_coordinates_of_of_and_lists_expand():
    ctx = _ctx(dims=(("chain_stiffness", (5.0, 10.0)), ("rate", (0.1, 0.2)), ("seed", (0, 1))))
    cs = _claims(_claim(of="{ chain_stiffness = 5.0, rate = [0.1, 0.2] }", than="{ chain_stiffness = 10.0 }"), ctx)
    assert [c.id for c in cs] == ["x[rate=0.1]", "x[rate=0.2]"]
    assert cs[1].than.coords == {"chain_stiffness": 10.0, "rate": 0.2}
    assert cs[1].of.coords == {"chain_stiffness": 5.0, "rate": 0.2}


def test_a_side_may_take_its_own_quantity():
    (c,) = _claims(_claim("ratio", of='{ chain_stiffness = 5.0 }',
                          than='{ chain_stiffness = 20.0, quantity = "plateau", window = [0.5, 1.0] }',
                          extra="value = 2.0\ntolerance = 0.5\n"))
    assert c.of.quantity == "peak" and c.than.quantity == "plateau" and dict(c.than.params) == {"window": (0.5, 1.0)}
    ds = _dataset([[8.0, 8.2, 7.8], [5, 5, 5], [4.0, 4.1, 3.9]])  # the plateau over 0.5-1: 0.75 x the peak
    v = cl.evaluate([c], ds)[0]
    assert v.tests[0].estimate == pytest.approx(8.0 / (0.75 * 4.0))


BAD = [
    ("misspelt key", lambda s: s.replace("relation =", "relaton ="), "claim[0].relaton", "relation"),
    ("unknown relation", lambda s: s.replace('"greater"', '"bigger"'), "claim[0].relation", "greater"),
    ("no paper words", lambda s: s.replace('paper = "softer chains peak higher"\n', ""), "claim[0].paper", "quote"),
    ("no source", lambda s: s.replace('source = "Fig. 4(a)"\n', ""), "claim[0].source", "say where"),
    ("bad id", lambda s: s.replace('"soft_higher"', '"../x"'), "claim[0].id", "letters"),
    ("unknown quantity", lambda s: s.replace('"peak"', '"peek"'), "claim[0].of.quantity", "peak"),
    ("unknown variable", lambda s: s.replace('"sigma_xy"', '"sigma_yx"'), "claim[0].of.variable", "sigma_xy"),
    ("value off the axis", lambda s: s.replace("of = { chain_stiffness = 5.0 }", "of = { chain_stiffness = 7.0 }"),
     "claim[0].of.chain_stiffness", "5, 10, 20"),
    ("a dimension left open", lambda s: s.replace("of = { chain_stiffness = 5.0 }", "of = {}"), "claim[0].of",
     "add chain_stiffness"),
    ("the seed selected", lambda s: s.replace("of = { chain_stiffness = 5.0 }", "of = { chain_stiffness = 5.0, seed = 0 }"),
     "claim[0].of.seed", "valid keys"),
    ("nothing to compare", lambda s: s.replace("than = { chain_stiffness = 20.0 }\n", ""), "claim[0].than", "than ="),
    ("equal without tolerance", lambda s: s.replace('"greater"', '"equal"'), "claim[0].tolerance", "add tolerance"),
    ("ratio without value", lambda s: s.replace('"greater"', '"ratio"') + "tolerance = 0.1\n", "claim[0].value",
     "add value"),
    ("a tolerance on greater", lambda s: s + "tolerance = 0.1\n", "claim[0].tolerance", "remove tolerance"),
    ("window outside the run", lambda s: s + "window = [5.0, 6.0]\n", "claim[0].of.window", "inside [0, 0.6]"),
    ("window reversed", lambda s: s + "window = [0.5, 0.1]\n", "claim[0].of.window", "window = [2.0, 3.0]"),
    ("a parameter the quantity takes not", lambda s: s + "level = 0.5\n", "claim[0].of.level", "remove level"),
    ("negative confidence", lambda s: s + "confidence = -1\n", "claim[0].confidence", "positive"),
    ("monotone along nothing", lambda s: s.replace('"greater"', '"monotone"').replace(
        "than = { chain_stiffness = 20.0 }\n", "").replace("of = { chain_stiffness = 5.0 }", 'along = "rate"'),
     "claim[0].along", "chain_stiffness"),
    ("argmax off the axis", lambda s: s.replace('"greater"', '"argmax"').replace(
        "than = { chain_stiffness = 20.0 }\n", "").replace("of = { chain_stiffness = 5.0 }",
                                                          'along = "chain_stiffness"\nmaximum_at = 7.0'),
     "claim[0].maximum_at", "5, 10, 20"),
    ("a profile quantity of a time series", lambda s: s.replace('"peak"', '"decay_length"') + "at = 0.5\n"
     "window = [0.0, 0.5]\n", "claim[0].of.variable", "profile"),
    ("units that differ", lambda s: s.replace("than = { chain_stiffness = 20.0 }",
                                              'than = { chain_stiffness = 20.0, quantity = "peak_strain" }'),
     "claim[0].than", "same units"),
    ("the same id twice", lambda s: s + GREATER, "claim[1].id", "its own id"),
]


@pytest.mark.parametrize("label,mutate,field,fix", BAD, ids=[b[0] for b in BAD])
def test_malformed_claims_are_refused_with_field_and_fix(tmp_path, label, mutate, field, fix):
    path = write_study(tmp_path, STUDY.format(claims=mutate(GREATER)), "c")
    with pytest.raises(StudyError) as err:
        load_study(path)
    msg = str(err.value)
    assert field in msg and "Fix:" in msg and fix in msg, msg


def test_a_malformed_claim_exits_2_and_leaves_the_store_untouched(tmp_path):
    out = tmp_path / "store"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    path = write_study(tmp_path, STUDY.format(claims=GREATER.replace('"greater"', '"grater"')), "c")
    r = cli("run", path, "--out", str(out), "--scheduler", "sync")
    assert r.returncode == 2 and "claim[0].relation" in r.stderr and "did you mean 'greater'" in r.stderr
    assert sorted(os.listdir(out)) == ["keep.txt"]


# --- whole runs: the dataset, status, the report, seeds until resolved -------------------------

def test_a_study_with_a_claim_runs_and_reports_its_verdict(tmp_path):
    path = write_study(tmp_path, STUDY.format(claims=GREATER), "c")
    out = str(tmp_path / "store")
    r = cli("run", path, "--out", out, "--scheduler", "sync", "--quiet", "--no-plot")
    assert r.returncode == 0, r.stderr
    assert "c: claims:" in r.stdout and "soft_higher:" in r.stdout
    with xr.open_dataset(os.path.join(out, "c.nc")) as ds:
        state = int(ds.claim_verdict.sel(claim="soft_higher"))
        assert ds.claim_verdict.attrs["flag_meanings"] == "contradicted unresolved supported"
        assert "packing_hash" in ds and ds.packing_hash.dims == ("chain_stiffness", "seed")
    s = cli("status", path, "--out", out)
    assert "soft_higher: " + {1: "SUPPORTED", 0: "UNRESOLVED", -1: "CONTRADICTED"}[state] in s.stdout
    rep = cli("report", path, "--out", out)
    assert rep.returncode == 0, rep.stderr
    text = open(os.path.join(out, "report.md")).read()
    row = [line for line in text.splitlines() if line.startswith("| soft_higher |")][0]
    assert "softer chains peak higher" in row and "Fig. 4(a)" in row and "(n=3)" in row and " SE" in row
    assert {1: "**supported**", 0: "unresolved", -1: "**contradicted**"}[state] in row
    # without study files: every dataset in the store, its claims read from the stored study text
    cli("report", "--out", out)
    assert row.split("|")[6] in open(os.path.join(out, "report.md")).read()


def test_a_seed_offset_moves_every_seed_and_changes_the_tasks(tmp_path):
    path = write_study(tmp_path, STUDY.format(claims=GREATER), "c")
    a, b = load_study(path), load_study(path, seed_offset=3)
    assert dict(b.dims)["seed"] == [3, 4, 5]
    assert sorted(t.scene["seed"] for t in b.tasks) == sorted(t.scene["seed"] + 3 for t in a.tasks)
    assert not {t.hash for t in a.tasks} & {t.hash for t in b.tasks}
    plotted = write_study(tmp_path, STUDY.format(claims=GREATER) + '[[plot]]\nstyle = "lines"\ny = "sigma_xy"\n'
                          'sel = { seed = 0 }\n', "c")
    assert load_study(plotted, seed_offset=3).plots[0]["sel"] == {"seed": 3}  # the first seed stays the first
    pulled = write_study(tmp_path, 'kind = "pulled_chain"\n[scene]\nlength = 5\nduration = 10.0\n', "p")
    assert load_study(pulled, seed_offset=3).tasks[0].hash == load_study(pulled).tasks[0].hash  # no seed to move


RESOLVE = STUDY.replace("seed = [0, 1, 2]", "").replace("strain = 0.6", "strain = {strain}") + """
[accuracy]
min_seeds = 2
max_seeds = {hi}
resolve_claims = true
"""


def test_unresolved_claims_get_seeds_in_rounds_and_the_same_seeds_on_replay(tmp_path):
    """Synthetic results: the claim's two points get seeds until the difference is resolved; a
    point no claim reads keeps min_seeds; a replay from the same results asks for the same."""
    st = load_study(write_study(tmp_path, RESOLVE.format(claims=GREATER, strain=0.6, hi=10), "r"))
    by = {}
    for t in st.tasks:
        by.setdefault(t.coords["chain_stiffness"], []).append(t)
    values = {5.0: [6.0, 4.0, 6.5, 6.2, 5.9, 6.1, 6.0, 5.8, 6.3, 6.1], 10.0: [5.0] * 10,
              20.0: [4.0, 6.0, 4.1, 3.8, 4.2, 3.9, 4.0, 4.1, 3.9, 4.0]}
    results, rounds = {}, []
    while True:
        points, todo = replay(st, results)
        rounds.append(sorted((t.coords["chain_stiffness"], t.coords["seed"]) for t in todo))
        if not todo:
            break
        for t in todo:
            results[t.hash] = _task_ds(values[t.coords["chain_stiffness"]][t.coords["seed"]])
    planned = {p.coords["chain_stiffness"]: p.planned for p in points}
    assert planned[10.0] == 2 and planned[5.0] == planned[20.0] > 2  # equal seeds on the claim's points
    assert rounds[0] == [(k, s) for k in (5.0, 10.0, 20.0) for s in (0, 1)]
    from chainshear.pipeline.adaptive import partial_dataset

    v = cl.evaluate(st.claims, partial_dataset(st, points, results))[0]
    assert v.state == cl.SUPPORTED and v.n_seeds == planned[5.0]
    points2, todo2 = replay(st, results)
    assert not todo2 and [p.planned for p in points2] == [p.planned for p in points]


def test_claims_sharing_a_point_each_ask_from_the_seeds_they_were_decided_on(tmp_path):
    """Two unresolved claims on the point k_c = 5: the first raises its seeds; the second's
    demand is computed from the seeds it was decided with, not from the first's new count."""
    two = GREATER + GREATER.replace('"soft_higher"', '"soft_above_mid"').replace(
        "than = { chain_stiffness = 20.0 }", "than = { chain_stiffness = 10.0 }")
    st = load_study(write_study(tmp_path, RESOLVE.format(claims=two, strain=0.6, hi=12), "r"))
    noisy = [5.0, 7.0, 3.0]
    results = {t.hash: _task_ds(noisy[t.coords["seed"]]) for t in st.tasks if t.coords["seed"] < 2}
    points, todo = replay(st, results)
    # both claims unresolved at 2 seeds with no difference at all: each asks for 2 n = 4, no more
    assert {p.coords["chain_stiffness"]: p.planned for p in points} == {5.0: 4, 10.0: 4, 20.0: 4}
    # each point was raised once: the second claim found k_c = 5 at its demand already
    assert {p.coords["chain_stiffness"]: p.claim_rounds for p in points} == {5.0: 1, 10.0: 1, 20.0: 1}


def test_a_claim_still_unresolved_at_max_seeds_says_so_with_its_numbers(tmp_path):
    """Two points with the same mean and a wide spread: the rounds go to max_seeds and stop;
    the verdict stays unresolved and its line gives the difference and its standard error."""
    st = load_study(write_study(tmp_path, RESOLVE.format(claims=GREATER, strain=0.6, hi=6), "r"))
    wide = [5.0, 7.0, 3.0, 6.0, 4.0, 5.5]
    results = {}
    while True:
        points, todo = replay(st, results)
        if not todo:
            break
        for t in todo:
            results[t.hash] = _task_ds(wide[t.coords["seed"]] + 0.01 * (t.coords["chain_stiffness"] == 5.0))
    planned = {p.coords["chain_stiffness"]: p.planned for p in points}
    assert planned == {5.0: 6, 10.0: 2, 20.0: 6}
    from chainshear.pipeline.adaptive import partial_dataset

    (v,) = cl.evaluate(st.claims, partial_dataset(st, points, results))
    assert v.state == cl.UNRESOLVED and v.n_seeds == 6 and not v.reason
    (line,) = cl.describe([v])
    assert "UNRESOLVED" in line and "Δ = +0.01 ±" in line and "SE" in line and "paired" not in line


def test_sigkill_during_claim_rounds_then_resume_gives_the_same_verdicts(tmp_path):
    path = write_study(tmp_path, RESOLVE.format(claims=GREATER, strain=4.0, hi=8).replace(
        "n_particles = 64", "n_particles = 256"), "k")
    ref = str(tmp_path / "ref")
    assert cli("run", path, "--out", ref, "--scheduler", "sync", "--quiet", "--no-plot").returncode == 0
    with xr.open_dataset(os.path.join(ref, "c.nc")) as a:
        assert int(a.n_seeds.max()) > 2  # the claim's rounds asked for seeds beyond the first round
    out = str(tmp_path / "killed")
    proc = _start(path, out, "--scheduler", "local", "--workers", "1")
    tasks_dir = os.path.join(out, "tasks")

    def n_files():
        return len([f for f in os.listdir(tasks_dir) if f.endswith(".nc") and not f.startswith(".tmp")]) \
            if os.path.isdir(tasks_dir) else 0

    _wait_for(lambda: n_files() >= 7)  # the first round had 6 tasks: killed during a claim round
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    r = cli("run", path, "--out", out, "--scheduler", "threads", "--workers", "2", "--quiet", "--no-plot")
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(os.path.join(ref, "c.nc")) as a, xr.open_dataset(os.path.join(out, "c.nc")) as b:
        for v in ("claim_verdict", "claim_estimate", "claim_standard_error", "claim_n_seeds", "n_seeds"):
            np.testing.assert_array_equal(a[v].values, b[v].values)
        np.testing.assert_array_equal(a.sigma_xy.values, b.sigma_xy.values)


def test_the_report_against_another_store_counts_flips_between_supported_and_contradicted(tmp_path):
    """The same study on two seed sets: each claim's verdict on the other store beside it, and
    a flip (supported on one, contradicted on the other) is counted and marked."""
    from chainshear.pipeline.report import _flips, write_report

    path = write_study(tmp_path, STUDY.format(claims=GREATER), "c")
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    run_study(load_study(path), a, scheduler="sync", quiet=True, plot=False, log=lambda *x: None)
    run_study(load_study(path, seed_offset=3), b, scheduler="sync", quiet=True, plot=False, log=lambda *x: None)
    text = open(write_report([path], a, against=b)).read()
    assert f"| on {b} |" in text and "flip(s) between supported and contradicted" in text
    row = [line for line in text.splitlines() if line.startswith("| soft_higher |")][0]
    assert row.count("|") == 8
    (c,) = load_study(path).claims
    yes, no, maybe = (cl.Verdict(c, s, [], []) for s in (cl.SUPPORTED, cl.CONTRADICTED, cl.UNRESOLVED))
    assert _flips([(yes, no), (no, yes), (yes, maybe), (yes, yes)]) == (2, 1)


# --- from the mutation run of pipeline/claims.py (docs/measured/mutation.md) -----------------------

def test_the_seeds_factor_of_an_unresolved_equivalence_is_z_error_over_the_distance_to_its_edge():
    """What the rounds ask for: z s / m, m the distance of the estimate from the nearer edge of the
    band (inside it) or from the band (outside it)."""
    t = cl._equivalence(0.3, 0.2, -0.5, 0.5, 2.0, False, "Δ", "")     # inside: the nearer edge is 0.2 away
    assert t.state == cl.UNRESOLVED and t.seeds_factor == pytest.approx(2.0 * 0.2 / 0.2)
    t = cl._equivalence(0.7, 0.15, -0.5, 0.5, 2.0, False, "Δ", "")    # outside, straddling: 0.2 beyond hi
    assert t.state == cl.UNRESOLVED and t.seeds_factor == pytest.approx(2.0 * 0.15 / 0.2)
    t = cl._equivalence(-0.3, 0.2, -0.5, 0.5, 2.0, False, "Δ", "")    # inside, nearer the low edge
    assert t.seeds_factor == pytest.approx(2.0)
    t = cl._equivalence(-0.7, 0.15, -0.5, 0.5, 2.0, False, "Δ", "")   # outside below
    assert t.seeds_factor == pytest.approx(2.0 * 0.15 / 0.2)
    assert cl._equivalence(0.5, 0.1, -0.5, 0.5, 2.0, False, "Δ", "").seeds_factor == math.inf  # on the edge


def test_a_ratio_above_its_band_is_contradicted():
    ds = _dataset([[10.0, 10.1, 9.9], [5, 5, 5], [4.0, 4.01, 3.99]])   # ratio 2.5 against 2 +- 0.3
    assert _verdict(_claim("ratio", extra="value = 2.0\ntolerance = 0.3\n"), ds).state == cl.CONTRADICTED


def test_a_baseline_enters_the_ratio_error_by_the_delta_method():
    a, c, b = np.array([6.0, 6.2, 5.8]), np.array([2.0, 2.1, 1.9]), np.array([4.0, 4.1, 3.9])
    ds = _dataset([a, c, b])
    (t,) = _verdict(_claim("ratio", extra="value = 2.0\ntolerance = 1.0\nbaseline = { chain_stiffness = 10.0 }\n"),
                    ds).tests
    A, B, C = a.mean(), b.mean(), c.mean()
    se = [x.std(ddof=1) / math.sqrt(3) for x in (a, b, c)]
    grad = [1 / (B - C), -(A - C) / (B - C) ** 2, (A - B) / (B - C) ** 2]
    assert t.estimate == pytest.approx((A - C) / (B - C))
    assert t.error == pytest.approx(math.sqrt(sum((g * e) ** 2 for g, e in zip(grad, se))))


def test_pairing_needs_two_shared_seeds_on_the_same_packings_and_both_sides_known():
    a = cl.Sample(np.array([0, 1]), np.array([1.0, 2.0]), ("p0", "p1"))
    assert cl._paired(a, cl.Sample(np.array([0, 1]), np.array([1.0, 3.0]), ("p0", "p1")))
    assert not cl._paired(a, cl.Sample(np.array([0, 1]), np.array([1.0, 3.0]), ("p0", "q1")))
    assert not cl._paired(a, cl.Sample(np.array([1, 2]), np.array([1.0, 3.0]), ("p1", "p2")))  # one in common
    assert not cl._paired(a, cl.Sample(np.array([0, 1]), np.array([1.0, 3.0]), None))
    assert not cl._paired(cl.Sample(np.array([0, 1]), np.array([1.0, 3.0]), None), a)


def test_paired_selections_with_different_seed_counts_covary_over_the_seeds_they_share():
    """An accuracy study's points may have run different numbers of seeds: the covariance of
    the means is n_common / (n_a n_b) times the seeds' covariance over the shared seeds."""
    a, b = [6.0, 6.5, 5.2], [4.1, 4.9, 0.0]
    ds = _dataset([a, [5, 5, 5], b], shared_packings=True, status=[[1, 1, 1], [1, 1, 1], [1, 1, 2]])
    (t,) = _verdict(_claim(), ds).tests
    xa, xb = np.array(a), np.array(b[:2])
    cov = np.cov(xa[:2], xb, ddof=1)[0, 1] * 2 / (3 * 2)
    var = xa.var(ddof=1) / 3 + xb.var(ddof=1) / 2 - 2 * cov
    assert t.paired and t.error == pytest.approx(math.sqrt(var))


def test_a_monotone_verdict_names_the_pairs_that_decide_it():
    along = _claim("monotone", of="{}", than=None, extra='along = "chain_stiffness"\ndirection = "decreasing"\n')
    v = _verdict(along, _dataset([[6, 7, 5], [5.5, 6.5, 4.5], [5, 6, 4]]))
    assert v.state == cl.UNRESOLVED
    assert v.figure.startswith("5→10: ") and "; 10→20: " in v.figure  # both pairs unresolved, both named
    v = _verdict(along, _dataset([[6, 6.1, 5.9], [5, 5.1, 4.9], [4.5, 5.5, 3.5]]))
    assert v.figure.startswith("10→20: ") and "5→10" not in v.figure  # the supported pair is not the reason
    assert [t.figure.split(":")[0] for t in v.tests] == ["5→10", "10→20"]


def test_the_dataset_holds_the_standard_error_of_each_single_test_claim():
    (c,) = _claims(_claim())
    (v,) = cl.evaluate([c], _dataset([[6, 6.1, 5.9], [5, 5, 5], [4, 4.1, 3.9]]))
    out = cl.dataset_variables([v])
    assert out["claim_standard_error"][1][0] == pytest.approx(v.tests[0].error) and v.tests[0].error > 0


def test_samples_are_measured_without_a_cache_too():
    (c,) = _claims(_claim())
    samples = cl.samples_of(c, _dataset([[6, 6.1, 5.9], [5, 5, 5], [4, 4.1, 3.9]]))
    assert [s.n for s in samples] == [3, 3] and samples[0].mean == pytest.approx(6.0)


def test_a_claim_states_its_relation_in_words():
    (c,) = _claims(_claim(extra="margin = 0.5\n"))
    assert c.statement == "peak of sigma_xy at chain_stiffness=5 > chain_stiffness=20 + 0.5"
    assert c.of.label == "chain_stiffness=5" and c.of.coords == {"chain_stiffness": 5.0}
    (m,) = _claims(_claim("monotone", of="{}", than=None, extra='along = "chain_stiffness"\ndirection = "increasing"\n'))
    assert m.statement == "peak of sigma_xy increasing along chain_stiffness"
    assert [s.label for s in m.sides] == ["chain_stiffness=5", "chain_stiffness=10", "chain_stiffness=20"]
    ctx = _ctx(dims=(("chain_stiffness", (5.0, 10.0)), ("rate", (0.1, 0.2)), ("seed", (0, 1))))
    (a,) = _claims(_claim("argmax", of="{ rate = 0.2 }", than=None, extra='along = "chain_stiffness"\n'
                          'maximum_at = 10.0\n'), ctx)
    assert a.statement == "peak of sigma_xy largest at chain_stiffness=10 (rate=0.2)"


def test_selections_by_a_string_coordinate():
    ctx = _ctx(dims=(("drag_law", ("projected", "horizontal")), ("seed", (0, 1))))
    (c,) = _claims(_claim(of='{ drag_law = "projected" }', than='{ drag_law = "horizontal" }'), ctx)
    assert c.of.coords == {"drag_law": "projected"} and c.than.coords == {"drag_law": "horizontal"}
    with pytest.raises(StudyError, match="not a value of drag_law"):
        _claims(_claim(of='{ drag_law = "literal" }', than='{ drag_law = "horizontal" }'), ctx)


@pytest.mark.parametrize("edit,field,words", [
    (lambda s: s.replace('relation = "greater"\n', ""), "claim[0].relation", "missing"),
    (lambda s: s + "confidence = 0\n", "claim[0].confidence", "e.g. confidence = 2.0"),
    (lambda s: s + "margin = -1\n", "claim[0].margin", "e.g. margin = 0.1"),
    (lambda s: s.replace('"peak"', '"fraction_near"').replace('variable = "sigma_xy"\n', "") + "at = 0.3\n"
     "distance = 0\n", "claim[0].of.distance", "positive"),
    (lambda s: s.replace('"peak"', '"value_at"') + "at = 5.0\n", "claim[0].of.at", "outside the runs"),
])
def test_refusals_say_what_is_wrong_and_give_a_working_fix(edit, field, words):
    ctx = cl.Context(where="s.toml", dims=(("chain_stiffness", (5.0, 20.0)), ("seed", (0, 1))),
                     variables={"sigma_xy": ("scalar", "force/length"), "y": ("per_particle", "length")},
                     sample_units="1", extents=(({}, 3.0),))
    with pytest.raises(StudyError) as err:
        _claims(edit(GREATER), ctx)
    assert field in str(err.value) and words in str(err.value), str(err.value)
    (ok,) = _claims(GREATER.replace('"peak"', '"value_at"') + "at = 0.3\n", ctx)  # inside the runs: accepted
    assert dict(ok.of.params) == {"at": 0.3}


def test_an_axis_of_one_value_is_not_offered_to_run_along():
    ctx = _ctx(dims=(("chain_stiffness", (5.0, 10.0)), ("rate", (0.1,)), ("seed", (0, 1))))
    with pytest.raises(StudyError) as err:
        _claims(_claim("monotone", of="{}", than=None, extra='along = "rate"\ndirection = "increasing"\n'), ctx)
    assert "use one of chain_stiffness" in str(err.value) and "rate" not in str(err.value).split("Fix:")[1]


def test_a_ratio_of_paired_selections_with_different_seed_counts_propagates_their_covariance():
    a, b = [8.0, 9.0, 7.4], [4.1, 4.9, 0.0]
    ds = _dataset([a, [5, 5, 5], b], shared_packings=True, status=[[1, 1, 1], [1, 1, 1], [1, 1, 2]])
    (t,) = _verdict(_claim("ratio", extra="value = 2.0\ntolerance = 1.0\n"), ds).tests
    xa, xb = np.array(a), np.array(b[:2])
    A, B = xa.mean(), xb.mean()
    g = np.array([1 / B, -A / B ** 2])
    cov = np.cov(xa[:2], xb, ddof=1)[0, 1] * 2 / (3 * 2)
    var = g[0] ** 2 * xa.var(ddof=1) / 3 + g[1] ** 2 * xb.var(ddof=1) / 2 + 2 * g[0] * g[1] * cov
    assert t.paired and t.estimate == pytest.approx(A / B) and t.error == pytest.approx(math.sqrt(var))


def test_an_undecidable_verdict_has_a_reason_and_no_figure():
    v = _verdict(_claim(), _dataset([[6.0], [5.0], [4.0]]))
    assert v.tests == [] and v.figure == "" and "one seed" in v.reason
