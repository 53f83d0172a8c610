"""Deliberate breakages of the numba kernels, each of which the suite must catch.

Mutation tools (mutmut, cosmic-ray) cannot see inside numba-compiled code, so for the engine's
kernels this table is the equivalent: each entry is a small, plausible bug -- a sign, a factor,
a dropped term, an index off by one -- in integration, Lees-Edwards geometry, every force term,
the topology, the neighbour list, the observables, checkpoints, cuts and the drive, with the
tests that should catch it.  The script applies each to a fresh copy of the tree, runs those
tests there with an empty numba cache (a cached caller keeps the callees it was compiled with,
so a shared cache could hide a broken kernel), and reports which test caught it.  It also runs
the same tests on the unbroken copy first: a breakage only counts as caught if they pass there.

    python -m tests.breakages               # every entry, two at a time; a markdown table
    python -m tests.breakages --jobs 1 le_offset_sign contacts_reaction

Not part of the test suite (each entry compiles the engine afresh: ~1 minute each); run it on
demand after changing kernels or tests, and update docs/measured/breakages.md.
"""

import argparse
import concurrent.futures
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

T_INTEGRATE = "tests/engine/test_integrate.py"
T_TERMS = "tests/engine/test_terms.py"
T_PARTITION = "tests/engine/test_partition.py"
T_SIM = "tests/engine/test_simulate.py"
T_OPTIONS = "tests/engine/test_options.py"
T_REGRESSION = "tests/test_regression.py"

#: (id, area, file, the exact text (once in the file), its replacement, tests to run, what it breaks)
BREAKAGES = [
    # -- integration
    ("integ_damping_sign", "integration", "engine/integrate.py", "    a = 1.0 - c\n", "    a = 1.0 + c\n",
     [T_INTEGRATE], "the mid-step damping factor (1 - c) becomes (1 + c)"),
    ("integ_half_kick", "integration", "engine/integrate.py", "    dtm = dt / mass\n", "    dtm = 0.5 * dt / mass\n",
     [T_INTEGRATE], "the force enters the kick with half its weight"),
    ("integ_drift", "integration", "engine/integrate.py", "pos[i, 1] + dt * vy, vx,", "pos[i, 1] + 0.5 * dt * vy, vx,",
     [T_INTEGRATE, T_REGRESSION], "positions drift at half the speed in y"),
    ("speed_alarm_off", "integration", "engine/integrate.py", "        if max(vz2, vb2) > vmax2:\n",
     "        if False:\n", [T_INTEGRATE], "the speed alarm never fires"),
    # -- the packing's identity
    ("packing_field_undeclared", "packing identity", "engine/scene.py",
     "    ftol: float = field(default=1e-3, metadata=fields.PACKING)\n", "    ftol: float = 1e-3\n",
     ["tests/engine/test_packing.py"], "a field FIRE reads (relax.ftol) is left out of the packing's identity"),
    # -- Lees-Edwards geometry and the drive
    ("le_offset_sign", "Lees-Edwards", "engine/space.py", "        dy -= Ly\n        dx -= offset\n",
     "        dy -= Ly\n        dx += offset\n", ["tests/engine/test_minimum_image.py"],
     "the minimum image across the sliding plane shifts the wrong way"),
    ("le_image_velocity", "Lees-Edwards", "engine/space.py", "        vx -= image_velocity\n",
     "        vx += image_velocity\n", [T_SIM, T_REGRESSION],
     "a particle leaving through the top keeps the wrong velocity jump"),
    ("le_wrap_offset", "Lees-Edwards", "engine/space.py", "        y = y + Ly\n        x += offset\n",
     "        y = y + Ly\n", ["tests/engine/test_space.py", T_REGRESSION],
     "a particle re-entering at the top is not shifted by the offset"),
    ("cyclic_rate_sign", "drive", "engine/space.py", "        return 2.0 * amplitude - s, -rate\n",
     "        return 2.0 * amplitude - s, rate\n", ["tests/engine/test_space.py", T_REGRESSION],
     "the cyclic protocol's reverse leg keeps the forward rate"),
    ("affine_centre", "drive", "engine/integrate.py", "            ux = rnow * (pos[i, 1] - 0.5 * Ly)\n",
     "            ux = rnow * pos[i, 1]\n", [T_OPTIONS], "the affine streaming profile is centred at y = 0"),
    ("margin_ignores_images", "drive", "engine/integrate.py", " + abs(rate2) * Ly * dt\n", "\n",
     [T_PARTITION], "the list's plane-part margin forgets that the images slide at rate * Ly"),
    # -- force terms
    ("contacts_reaction", "contacts", "engine/terms/contacts.py", "        force[j, 0] -= fx\n",
     "        force[j, 0] += fx\n", [T_TERMS], "Newton's third law broken for contacts (x)"),
    ("contacts_energy_factor", "contacts", "engine/terms/contacts.py", "            e += 0.5 * cp.kg * d * d\n",
     "            e += cp.kg * d * d\n", [T_TERMS], "contact energy twice the force's potential"),
    ("contacts_virial_factor", "contacts", "engine/terms/contacts.py",
     "            f = cp.kg * (s - r) / r if r > 1e-12 else 0.0\n",
     "            f = 0.5 * cp.kg * (s - r) / r if r > 1e-12 else 0.0\n", [T_TERMS], "contact virial at half the force"),
    ("bonds_rest_length", "bonds", "engine/terms/bonds.py",
     "        r = math.sqrt(dx * dx + dy * dy)\n        f = kb * (bp.rest[b] - r) / r\n        force[i, 0]",
     "        r = math.sqrt(dx * dx + dy * dy)\n        f = kb * (0.95 * bp.rest[b] - r) / r\n        force[i, 0]",
     [T_TERMS], "bond forces about a rest length 5 % short of the energy's"),
    ("bonds_ignore_broken", "bonds", "engine/terms/bonds.py",
     "    kb = bp.kb\n    for b in range(bp.bi.shape[0]):\n        if not bp.alive[b]:\n            continue\n",
     "    kb = bp.kb\n    for b in range(bp.bi.shape[0]):\n", [T_TERMS], "a broken bond still pulls"),
    ("bending_stiffness", "bending", "engine/terms/bending.py", "    g = -ap.kappa * psi\n",
     "    g = -0.5 * ap.kappa * psi\n", [T_TERMS], "bending force at half its energy's gradient"),
    ("bending_centre", "bending", "engine/terms/bending.py", "        force[b, 0] -= fax + fcx\n",
     "        force[b, 0] -= fax\n", [T_TERMS], "the centre bead does not take the end beads' reaction"),
    ("breaking_threshold", "breaking", "engine/terms/breaking.py", "        lim = bp.limit * bp.rest[b]\n",
     "        lim = bp.limit\n", [T_TERMS], "the break length is not scaled by the rest length"),
    ("breaking_mapping", "breaking", "engine/terms/breaking.py", "1.0 + float(scene.chains.break_strain)",
     "float(scene.chains.break_strain) + 1.05", [T_TERMS], "break_strain maps to a threshold 5 % too far"),
    ("breaking_keeps_exclusion", "breaking", "engine/terms/breaking.py", "        excl_next[i] = -1\n",
     "        excl_next[i] = excl_next[i]\n", [T_TERMS], "freed beads stay excluded from each other's contacts"),
    # -- topology
    ("topology_angles_short", "topology", "engine/topology.py", "            for k in range(int(L) - 2):\n",
     "            for k in range(int(L) - 3):\n", ["tests/engine/test_topology.py", T_TERMS],
     "each chain's last angle is missing"),
    ("topology_exclusion_swap", "topology", "engine/topology.py", "            excl_prev[bj] = bi\n",
     "            excl_prev[bi] = bj\n", ["tests/engine/test_topology.py", T_PARTITION],
     "the backward exclusion is stored on the wrong bead"),
    # -- neighbour list
    ("list_no_skin", "neighbour list", "engine/partition.py",
     "                rc = s + skin\n                # branch-free: about a quarter",
     "                rc = s\n                # branch-free: about a quarter", [T_PARTITION],
     "the bulk search drops the skin"),
    ("list_no_reach", "neighbour list", "engine/partition.py",
     "    sx, sy, sr = cells.x, cells.y, cells.r\n    skin = nl.skin + nl.reach",
     "    sx, sy, sr = cells.x, cells.y, cells.r\n    skin = nl.skin", ["tests/test_extending.py"],
     "the bulk search ignores the declared terms' reach (an attractive term misses pairs)"),
    ("list_stencil_shift", "neighbour list", "engine/partition.py",
     "                    col = min(int(xs / cw), ncx - 1) + k - 3\n",
     "                    col = min(int(xs / cw), ncx - 1) + k - 2\n", [T_PARTITION, "tests/engine/test_minimum_image.py"],
     "the stencil's row above is one column off"),
    ("list_margin_bulk", "neighbour list", "engine/integrate.py", "        margin[0] -= 2.0 * vb\n",
     "        margin[0] -= 0.0 * vb\n", [T_PARTITION], "the bulk list's margin never shrinks: it is never tested"),
    ("list_cross_test_skips_zone", "neighbour list", "engine/partition.py", "        if use_skip and skip[i]:\n            continue\n        dx, dy = _since(",
     "        if skip[i]:\n            continue\n        dx, dy = _since(", [T_PARTITION],
     "the plane part's staleness test ignores the plane particles"),
    ("list_plane_rows_shift_sign", "neighbour list", "engine/partition.py",
     "        ux = mean[b, 0] + shift - mean[a, 0]\n", "        ux = mean[b, 0] - shift - mean[a, 0]\n",
     [T_PARTITION, T_REGRESSION], "the plane part's quick staleness test (its four rows) takes the offset's change "
     "the wrong way"),
    ("list_plane_rows_no_shift", "neighbour list", "engine/partition.py",
     "        ux = mean[b, 0] + shift - mean[a, 0]\n", "        ux = mean[b, 0] - mean[a, 0]\n", [T_PARTITION],
     "the plane part's quick staleness test forgets the offset's change (it then finds few stale lists: "
     "the same results, slower)"),
    ("list_compact_prefix", "neighbour list", "engine/partition.py", "    out = p\n", "    out = lo\n",
     [T_PARTITION], "the bulk part's compaction (particles joining the plane part) writes over the pairs it kept in "
     "place"),
    ("list_hit_block_below", "neighbour list", "engine/partition.py",
     "        hit[s - 1 if s > 0 else nb - 1] = True\n", "", [T_PARTITION],
     "a particle joining the plane part leaves its pairs with the strip below in the bulk part (only its own "
     "strip's block is compacted): those pairs are then listed twice"),
    ("list_gap_end_kept", "neighbour list", "engine/partition.py",
     "                end[b] = _compact_block(zone, pi, pj, pc, seg[b], end[b])\n",
     "                _compact_block(zone, pi, pj, pc, seg[b], end[b])\n", [T_PARTITION],
     "a compacted bulk block keeps its old end: the dropped pairs' stale copies past its new end are summed again"),
    ("list_gaps_after_build", "neighbour list", "engine/partition.py",
     "    seg[nstrips + 1] = count\n    _no_gaps(nl.blocks)\n", "    seg[nstrips + 1] = count\n", [T_PARTITION],
     "a full rebuild on one thread leaves the blocks' ends of the list before it"),
    ("list_close_gaps_plane", "neighbour list", "engine/partition.py",
     "        _move_down(pi, pj, pc, cross[0], cross[nseg], cross[0] - gap)\n", "", [T_PARTITION],
     "closing the bulk part's gaps (before observables read the whole list) moves the plane part's offsets but not "
     "its pairs: its blocks then sum the bulk pairs left behind"),
    ("list_full_bulk_reference", "neighbour list", "engine/partition.py",
     "                if full:\n                    set_reference(nl.bulk, pos, Ly, ncy, strain)\n", "", [T_PARTITION],
     "a full rebuild leaves the bulk part's reference (the origin of its staleness test) at the previous build"),
    ("list_zone_cells_row_above", "neighbour list", "engine/partition.py",
     "            near[cy + 1 if cy < ncy - 1 else 0] = True\n", "", [T_PARTITION],
     "a plane-part rebuild leaves out the cell row above each zone particle's"),
    ("list_blocks_sort_block_kept", "neighbour list", "engine/partition.py",
     "            blk[p - start] = b\n", "            blk[p - start] = min(b, nb - 1)\n",
     [T_PARTITION], "the plane part's sort into blocks moves the pairs that fit no block into the last block"),
    ("list_blocks_units_reversed", "neighbour list", "engine/partition.py",
     "            c = at[u, k]\n            at[u, k] = slot\n",
     "            c = at[nch - 1 - u, k]\n            at[nch - 1 - u, k] = slot\n", [T_PARTITION],
     "the sort into blocks, in units, places each block's units in reverse order (not one stable sort)"),
    ("list_plane_search_skips_bulk", "neighbour list", "engine/partition.py",
     "                    if zone[j] and j < i:  # a zone pair", "                    if j < i:  # a zone pair",
     [T_PARTITION], "the plane part's search passes over every partner of smaller index, not only the zone ones"),
    ("list_threaded_plane_chunk_edge", "neighbour list", "engine/partition.py",
     "min(lo + CROSS_CHUNK, n), b, b + stride - 1,", "min(lo + CROSS_CHUNK - 1, n), b, b + stride - 1,",
     [T_PARTITION],
     "the threaded plane search skips the last particle of each chunk"),
    ("list_threaded_plane_no_fallback", "neighbour list", "engine/partition.py",
     "        if lens[u] >= stride:\n            return False\n",
     "        if lens[u] >= 10 * stride:\n            return False\n", [T_PARTITION],
     "a unit of the threaded searches (a chunk of the plane search) that outgrows its share overwrites the next "
     "one's pairs"),
    ("list_row_index_kept", "neighbour list", "engine/partition.py",
     "    ref.strain[0] = strain\n    ref.indexed[0] = 0\n", "    ref.strain[0] = strain\n", [T_PARTITION],
     "a build keeps the previous reference's row index: the threaded bulk test then sums each row over the "
     "particles that were in it at the build before"),
    ("list_bulk_units_last_row", "neighbour list", "engine/partition.py",
     "for r in range(q * SLACK_ROWS, min(q * SLACK_ROWS + SLACK_ROWS, nrows)):",
     "for r in range(q * SLACK_ROWS, min(q * SLACK_ROWS + SLACK_ROWS - 1, nrows)):", [T_PARTITION],
     "the threaded bulk test's units leave the last of their rows out"),
    ("list_row_index_offsets", "neighbour list", "engine/partition.py",
     "        row_at[r + 1] += row_at[r]\n", "        row_at[r + 1] = row_at[r]\n", [T_PARTITION],
     "the row index's offsets are not summed up: its rows overlap, and the threaded bulk test sums them over "
     "the wrong particles"),
    ("list_second_test_unbuilt_index", "neighbour list", "engine/partition.py",
     "    if ref.indexed[0] != 0:\n        order, row_at = ref.order, ref.row_at\n",
     "    if True:\n        order, row_at = ref.order, ref.row_at\n", [T_PARTITION],
     "the bulk part's second test (particles joined the plane part) reads the row index where none was built "
     "(on one thread): the rows it sums again come out empty"),
    # -- threads: the units handed out as claimed (engine.threads)
    ("threads_blocks_claims_kept", "threads", "engine/integrate.py",
     "    clear(claims, nb)\n", "",
     ["tests/engine/test_threads.py"],
     "the force blocks' claims are not cleared before each force sum: on threads the blocks, claimed and "
     "finished in the first sum, are never summed again"),
    ("threads_odd_block_early", "threads", "engine/integrate.py",
     "                if b % 2 == 1 and not (finished(claims, b - 1)",
     "                if False and not (finished(claims, b - 1)",
     ["tests/engine/test_threads.py"],
     "an odd force block does not wait for the even blocks beside it: on threads a particle's odd-block "
     "pairs may be summed before its even-block ones (and into the same forces at once)"),
    ("threads_block_order", "threads", "engine/integrate.py",
     "    return 2 * k if u % 2 == 1 else 2 * k - 1\n", "    return u\n",
     ["tests/engine/test_threads.py"],
     "the force blocks are listed in plain order: on one thread an odd block is summed before the even block "
     "after it, so a particle's sum order depends on the thread count"),
    ("threads_chunks_claims_kept", "threads", "engine/integrate.py",
     "        clear(flags, nchunks)\n", "",
     ["tests/engine/test_threads.py"],
     "the leap-frog chunks' claims are not cleared before each step: on threads only the first step moves "
     "the particles"),
    # -- observables
    ("stress_sign", "observables", "engine/observe.py", "    sxy = -wxy / area\n", "    sxy = wxy / area\n",
     ["tests/engine/test_physics.py", T_REGRESSION], "sigma_xy with the wrong sign"),
    ("f_perp_component", "observables", "engine/observe.py", "            sy += abs(dy)\n", "            sy += abs(dx)\n",
     ["tests/engine/test_physics.py", T_REGRESSION], "f_perp measures the flow-parallel extent"),
    ("profile_bins", "observables", "engine/observe.py", "        b = int(pos[i, 1] / h)\n",
     "        b = int(pos[i, 1] / h / 2)\n", [T_SIM, T_OPTIONS], "the velocity profile's slabs are twice as tall"),
    ("kinetic_mass", "observables", "engine/observe.py", "        kxy += mass * vel[i, 0] * vel[i, 1]\n",
     "        kxy += vel[i, 0] * vel[i, 1]\n", [T_OPTIONS], "the kinetic stress forgets the mass"),
    ("chain_com_offset", "observables", "engine/observe.py", "        cx -= k * offset\n", "        cx += k * offset\n",
     ["tests/engine/test_physics.py", T_REGRESSION], "a chain centre folded across the sliding plane shifts the wrong way"),
    # -- checkpoints
    ("checkpoint_velocities", "checkpoints", "engine/sheared.py", '        self.vel[:] = st["vel"]\n', "",
     [T_SIM], "a restored run starts from rest"),
    ("checkpoint_reference", "checkpoints", "engine/partition.py", '"zone": t.zone, "ref_pos": t.bulk.pos, ',
     '"zone": t.zone, ', [T_SIM], "the bulk list's reference positions are not in the checkpoint"),
    ("checkpoint_plane_rows", "checkpoints", "engine/partition.py", "            set_edges(ref, self.parts.ncy)\n",
     "            pass\n", [T_PARTITION], "a restored list does not find its references' particles at the sliding "
     "plane again (its quick staleness test then finds nothing: the same results, slower)"),
    ("checkpoint_topology", "checkpoints", "engine/sheared.py",
     '                st[f"term_{term.name}_{key}"] = arr.copy()\n', "                pass\n", [T_TERMS],
     "the broken bonds are not in the checkpoint"),
    # -- cuts from longer runs
    ("prefix_ignores_settings", "cuts", "engine/simulate.py",
     "        if _settings(getattr(short.observables, name)) != _settings(getattr(long.observables, name)):\n",
     "        if False:\n", [T_SIM], "a run is cut from one that observed with other settings"),
    ("prefix_longer_allowed", "cuts", "engine/simulate.py", " or ks.extent(short) > kl.extent(long):\n", ":\n",
     [T_SIM], "a longer run is taken for the first part of a shorter one"),
    ("trajectory_without_packing", "cuts", "pipeline/convert.py", ',\n                   "packing": packing_hash}', "}",
     ["tests/pipeline/test_runner.py::test_nothing_is_cut_across_a_change_of_the_preparation"],
     "the trajectory key forgets the packing (issue 25's latent bug)"),
]


#: breakages tried and found *equivalent* (no result can change), kept so that nobody tries them
#: again as if they were holes: (id, file, the change, why no test can catch it)
EQUIVALENT = [
    ("checkpoint_margin", "engine/partition.py", "the list's remaining margins (nl.margin) left out of the checkpoint",
     "a margin is a lower bound of the exact slack, lowered each step by an upper bound of the motion and reset "
     "to the exact slack at each test, so it is negative whenever the exact slack is: the list is rebuilt at the "
     "first step where the exact slack is negative whatever the margins were. A resumed run without them tests "
     "once more at its first step and is otherwise the same (checked: nine checkpoints, the same bits and the "
     "same 83 rebuilds)"),
]


def copy_tree(dest):
    """The repository's tracked files in ``dest``, importable as ``chainshear`` (see :func:`tree_env`)."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        src = os.path.join(ROOT, f)
        if not os.path.isfile(src):
            continue
        os.makedirs(os.path.dirname(os.path.join(dest, f)) or dest, exist_ok=True)
        shutil.copy2(src, os.path.join(dest, f))
    # the package as installed: chainshear.engine -> engine/, chainshear.pipeline -> pipeline/
    pkg = os.path.join(dest, "_pkg", "chainshear")
    os.makedirs(pkg)
    open(os.path.join(pkg, "__init__.py"), "w").close()
    for name in ("engine", "pipeline"):
        os.symlink(os.path.join(dest, name), os.path.join(pkg, name))


def tree_env(tree):
    """The environment that imports the copy ``tree`` as ``chainshear`` (and its ``tests``), with
    a numba cache of its own; references are not required (a developer's run)."""
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "CHAINSHEAR_REQUIRE_REFERENCES")}
    env["PYTHONPATH"] = os.path.join(tree, "_pkg") + os.pathsep + tree
    env["NUMBA_CACHE_DIR"] = os.path.join(tree, "_numba")
    return env


def _run_tests(tree, tests):
    env = tree_env(tree)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-rf", *tests],
                          cwd=tree, env=env, capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    failed = re.findall(r"^FAILED (\S+)", out, re.M) or re.findall(r"^ERROR (\S+)", out, re.M)
    return proc.returncode, failed, time.perf_counter() - t0, out


def check(entry, keep=False):
    """(id, caught, the catching test or why not, seconds) for one breakage."""
    bid, area, path, old, new, tests, what = entry
    with tempfile.TemporaryDirectory(prefix=f"breakage-{bid}-") as tree:
        copy_tree(tree)
        target = os.path.join(tree, path)
        with open(target) as f:
            text = f.read()
        if text.count(old) != 1:
            return bid, False, f"the text to break occurs {text.count(old)} times in {path}", 0.0
        with open(target, "w") as f:
            f.write(text.replace(old, new))
        rc, failed, secs, out = _run_tests(tree, tests)
        if rc == 0:
            return bid, False, "not caught: " + " ".join(tests), secs
        if not failed:
            return bid, False, "the tests did not run: " + out[-400:].replace("\n", " "), secs
        return bid, True, failed[0], secs


def control(tests):
    """The same tests on the unbroken copy: they must pass, or a 'catch' means nothing."""
    with tempfile.TemporaryDirectory(prefix="breakage-control-") as tree:
        copy_tree(tree)
        return _run_tests(tree, sorted(set(tests)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ids", nargs="*", help="only these entries")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-control", action="store_true")
    args = ap.parse_args(argv)
    entries = [e for e in BREAKAGES if not args.ids or e[0] in args.ids]
    if not args.no_control:
        rc, failed, secs, out = control([t for e in entries for t in e[5]])
        if rc != 0:
            print(f"control failed: the unbroken tree fails {failed or out[-800:]}")
            return 2
        print(f"control: the named tests pass on the unbroken tree ({secs:.0f} s)", flush=True)
    results = {}
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        for bid, caught, how, secs in pool.map(check, entries):
            results[bid] = (caught, how, secs)
            print(f"{bid}: {'caught by ' + how if caught else how} ({secs:.0f} s)", flush=True)
    print("\n| breakage | area | what it breaks | caught by |\n|---|---|---|---|")
    for bid, area, path, _, _, _, what in entries:
        caught, how, _ = results[bid]
        print(f"| `{bid}` ({path}) | {area} | {what} | {('`' + how + '`') if caught else '**' + how + '**'} |")
    print("\nTried and equivalent (not run; see EQUIVALENT in tests/breakages.py):")
    for bid, path, what, why in EQUIVALENT:
        print(f"- `{bid}` ({path}): {what}. {why}")
    missed = [b for b, (c, _, _) in results.items() if not c]
    print(f"\n{len(results) - len(missed)} of {len(results)} caught" + (f"; not caught: {', '.join(missed)}" if missed else ""))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
