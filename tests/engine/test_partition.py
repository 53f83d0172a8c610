"""Neighbour lists against brute force, under sliding boundaries and during long sheared runs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chainshear.engine import Chains, Numerics, Protocol, Scene, prepare
from chainshear.engine.partition import NeighborList
from tests.engine.lists import brute_force_pairs, build_all, bulk_pairs, check_blocks, plane_pairs
from chainshear.engine import ShearedPacking
from tests.conftest import random_config


def _as_set(pi, pj, n):
    return {(min(a, b), max(a, b)) for a, b in zip(pi[:n].tolist(), pj[:n].tolist())}


def _list(pos, rad, L, offset, skin, excl=(None, None)):
    nl = NeighborList(pos.shape[0], L, L, rad.max(), skin, excl_prev=excl[0], excl_next=excl[1])
    n = build_all(nl.t, pos, rad, L, L, offset)
    assert n <= nl.pi.shape[0]
    return nl.pi[:n], nl.pj[:n], n


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), frac=st.floats(0.0, 1.0, exclude_max=True), skin=st.sampled_from([0.3, 1.0, 2.0]))
def test_list_equals_brute_force_at_random_offsets(seed, frac, skin):
    L = 30.0
    pos, rad = random_config(150, L, seed)
    offset = frac * L
    pi, pj, n = _list(pos, rad, L, offset, skin)
    pairs = list(zip(pi.tolist(), pj.tolist()))
    assert len(pairs) == len(set((min(a, b), max(a, b)) for a, b in pairs)), "a pair was found twice"
    assert _as_set(pi, pj, n) == set(brute_force_pairs(pos, rad, L, L, offset, skin, None, None))


def test_no_duplicates_at_zero_offset_and_exclusions_respected():
    L = 24.0
    pos, rad = random_config(80, L, 5)
    prev = np.full(80, -1, dtype=np.int32)
    nxt = np.full(80, -1, dtype=np.int32)
    nxt[:9] = np.arange(1, 10)
    prev[1:10] = np.arange(0, 9)
    pi, pj, n = _list(pos, rad, L, 0.0, 1.0, (prev, nxt))
    got = _as_set(pi, pj, n)
    assert len(got) == n
    assert got == set(brute_force_pairs(pos, rad, L, L, 0.0, 1.0, prev, nxt))
    assert not any((k, k + 1) in got for k in range(9))


@pytest.mark.parametrize("plane_rows", [1, 2])
def test_list_stays_complete_during_a_long_sheared_run(plane_rows):
    """Every contact present after many steps (band moving, offset wrapping) is in the list; its
    two parts (bulk, sliding plane) never hold a pair twice; the plane part is rebuilt more
    often than the whole."""
    scene = Scene(n_particles=512, chains=Chains(count=1, length=22), protocol=Protocol(rate=0.2, strain=3.0),
                  numerics=Numerics(plane_rows=plane_rows))
    sim = ShearedPacking(scene, prepare(scene))
    sim.ready()
    for _ in range(30):
        sim.advance(97)
        off = sim.offset_at(sim.step)
        nl = sim.nl
        pi, pj, _ = nl.pairs()
        pairs = list(zip(pi.tolist(), pj.tolist()))
        listed = _as_set(pi, pj, len(pi))
        assert len(listed) == len(pairs)
        contacts = set(brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, off, 0.0, sim.topology.excl_prev, sim.topology.excl_next))
        assert contacts <= listed
    assert sim.n_cross_builds > sim.n_builds >= 1


def test_the_list_keeps_up_with_images_that_outrun_the_particles():
    """At a high rate the images slide past the sliding plane faster than any particle moves (the
    plane slips: README "High rates"), so the plane part's margin must count the images' own
    motion, rate * Ly per unit time.  Every contact is listed at every step of such a run."""
    scene = Scene(n_particles=256, protocol=Protocol(rate=0.5, strain=1.5))
    sim = ShearedPacking(scene, prepare(scene))
    sim.ready()
    steps = int(round(1.5 / (0.5 * scene.numerics.dt)))
    for _ in range(steps):
        sim.advance(1)
        pi, pj, _ = sim.nl.pairs()
        listed = _as_set(pi, pj, len(pi))
        contacts = set(brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, sim.offset_at(sim.step), 0.0, None, None))
        assert contacts <= listed, (sim.step, contacts - listed)
    assert sim.n_cross_builds > 10


def test_two_part_list_equals_brute_force_right_after_a_rebuild():
    scene = Scene(n_particles=512, protocol=Protocol(rate=0.1, strain=1.0))
    sim = ShearedPacking(scene, prepare(scene))
    sim.advance(1500)
    off = sim.offset_at(sim.step)
    nl = sim.nl
    nl.invalidate()
    sim.ready()
    got = _as_set(nl.pi, nl.pj, nl.npairs)
    assert len(got) == nl.npairs
    assert got == set(brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, off, scene.numerics.skin, None, None))
    assert nl.counts[1] > 0 and nl.zone.any() and not nl.zone.all()


def test_fast_particles_join_the_plane_part_and_every_contact_stays_listed_once():
    """numerics.fast_deviation: when the bulk goes stale because a chain drags a few disks ahead
    of their rows, those disks move to the often-rebuilt part instead of a full rebuild.  At every
    step every contact is listed, no pair twice, and no bulk pair touches a zone particle; the
    zone does grow, and there are fewer full rebuilds than with the knob off.  And the blocks that
    threads share stay sound: those of one colour never write one particle (lists.check_blocks)."""
    base = Scene(n_particles=1024, chains=Chains(count=1, length=64), protocol=Protocol(rate=0.05, strain=3.0))
    pk = prepare(base)
    builds = {}
    for fast in (0.0, 0.25):
        scene = base.replace(numerics=Numerics(fast_deviation=fast))
        sim = ShearedPacking(scene, pk)
        sim.ready()
        sim.advance(1500)
        grew = gaps = 0  # steps at which the zone grew without a full rebuild; the bulk part had gaps
        rest = steps = 0  # pairs that fit no block, summed over the steps
        before = (sim.n_builds, int(sim.nl.zone.sum()))
        for step in range(600):
            sim.advance(1)
            nl = sim.nl
            zone = nl.zone
            now = (sim.n_builds, int(zone.sum()))
            grew += now[0] == before[0] and now[1] > before[1]
            gaps += nl.has_gaps
            before = now
            (bi, bj), (ci, cj) = bulk_pairs(nl), plane_pairs(nl)
            assert not (zone[bi] | zone[bj]).any(), "a bulk pair with a zone particle"
            assert (zone[ci] | zone[cj]).all(), "a plane-part pair without a zone particle"
            pi, pj, n = np.r_[bi, ci], np.r_[bj, cj], bi.size + ci.size
            listed = _as_set(pi, pj, n)
            assert len(listed) == n, "a pair listed twice"
            off = sim.offset_at(sim.step)
            contacts = set(brute_force_pairs(sim.pos, sim.rad, sim.Lx, sim.Ly, off, 0.0, sim.topology.excl_prev,
                                             sim.topology.excl_next))
            assert contacts <= listed, f"step {sim.step}: contacts missing from the list"
            rest += check_blocks(nl)
            steps += 1
        assert rest <= 0.01 * steps * n, "more than 1% of the pairs fit no block (summed on one thread)"
        builds[fast] = sim.n_builds
        if fast:
            assert grew > 0, "no bulk particle ever joined the plane part"
            assert gaps > 0, "the bulk part never kept a gap"
    assert builds[0.25] < builds[0.0]


def test_a_run_restored_while_the_plane_part_holds_zoned_particles_continues_bit_for_bit():
    """The zoned particles, the compacted bulk part (with its blocks' gaps) and both references
    travel in the state: a run restored at a step where the plane part holds extra particles
    continues exactly as the uninterrupted one.  And a state from before the gaps (no block
    ends in it) restores as a list without gaps, and continues with the same bits too."""
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=64), protocol=Protocol(rate=0.05, strain=3.0))
    pk = prepare(scene)
    a = ShearedPacking(scene, pk)
    a.ready()
    a.advance(1500)
    plane_rows = a.nl.plane_rows
    for _ in range(2000):  # to a step where zoned particles sit in the plane part
        rows = a.nl.bulk.row
        if (a.nl.zone & (rows >= plane_rows) & (rows < a.nl.ncy - plane_rows)).any() and a.nl.has_gaps:
            break
        a.advance(1)
    else:
        pytest.fail("no particle was zoned")
    st = {k: np.array(v, copy=True) for k, v in a.state().items()}
    b = ShearedPacking(scene, pk)
    b.restore(st)
    for ra, rb in ((a.nl.bulk, b.nl.bulk), (a.nl.cross, b.nl.cross)):  # not in the state: found from the rows
        k = int(ra.nedge[0])
        assert int(rb.nedge[0]) == k and ra.edge[:k].tobytes() == rb.edge[:k].tobytes()
    a.nl.close_gaps()  # a state as one from before the gaps: the same pairs, no gap, no block ends
    old = {k: np.array(v, copy=True) for k, v in a.state().items() if k != "nl_bulk_end"}
    c = ShearedPacking(scene, pk)
    c.restore(old)
    assert not c.nl.has_gaps and c.nl.blocks.end.tobytes() == a.nl.blocks.end.tobytes()
    a.advance(700)
    b.advance(700)
    c.advance(700)
    for x in (b, c):
        assert a.pos.tobytes() == x.pos.tobytes() and a.vel.tobytes() == x.vel.tobytes()
        assert (a.n_builds, a.n_cross_builds) == (x.n_builds, x.n_cross_builds)


def test_a_particle_that_joins_the_plane_part_leaves_none_of_its_pairs_in_the_bulk_part():
    """One bulk disk running ahead of its row joins the plane part (``zone_fast``): its bulk
    pairs lie in its strip's block and in the one below (its partners of the strip below), and
    both drop them, so that every pair of the list is listed once, none of a zone particle in
    the bulk part -- with gaps and with the gaps closed at once."""
    from chainshear.engine.partition import CHECK, CROSS, FULL, try_refresh

    n = 4096
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    for gaps in (True, False):
        pos, rad = random_config(n, L, 7)
        nl = NeighborList(n, L, L, rad.max(), 1.0, fast_deviation=0.25, gaps=gaps)
        assert _refresh(nl, try_refresh, pos, rad, L, 0.0, 0.0, FULL) == FULL
        label, zone, blk = nl.blocks.label, nl.zone, nl.blocks
        nb = blk.bulk.shape[0] - 2
        k = nb // 2  # a pair of block k between strips k and k + 1: its upper disk's pair in the block below it
        pi, pj = nl.pi[blk.bulk[k]:blk.end[k]], nl.pj[blk.bulk[k]:blk.end[k]]
        upper = np.r_[pi[label[pi] == k + 1], pj[label[pj] == k + 1]]
        i = int(upper[0])
        assert not zone[i] and label[i] == k + 1
        pos[i, 0] = (pos[i, 0] + 0.8) % L  # far ahead of its row
        nl.parts.margin[:] = -1.0
        assert _refresh(nl, try_refresh, pos, rad, L, 0.0, 0.0, CHECK) == CROSS
        assert zone[i], "the disk did not join the plane part"
        bi, bj = bulk_pairs(nl)
        assert not (zone[bi] | zone[bj]).any(), "a bulk pair of a zone particle"
        pi, pj, _ = nl.pairs()
        assert len(_as_set(pi, pj, len(pi))) == len(pi), "a pair listed twice"
        assert nl.has_gaps == gaps


def test_a_list_that_keeps_gaps_sums_the_bits_of_one_that_closes_them():
    """A chain run whose list keeps a gap at the end of each bulk block that dropped pairs (the
    default: contacts the one pair term) and the same run with a list that closes them at
    every such event (as a scene with a second pair term has) give the same bits: no pair
    changes its place within its block.  The gaps do occur, and closing them leaves the list
    the other run has."""
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=64), protocol=Protocol(rate=0.05, strain=3.0))
    pk = prepare(scene)
    a, b = ShearedPacking(scene, pk), ShearedPacking(scene, pk)
    assert a.nl.parts.gaps
    b.nl._set(b.nl.parts._replace(gaps=np.bool_(False)))
    for sim in (a, b):
        sim.ready()
    seen = 0
    for _ in range(30):
        a.advance(100)
        b.advance(100)
        seen += a.nl.has_gaps
        assert not b.nl.has_gaps
        assert a.pos.tobytes() == b.pos.tobytes() and a.vel.tobytes() == b.vel.tobytes()
        assert [x.tobytes() for x in a.nl.pairs()] == [x.tobytes() for x in b.nl.pairs()]
    assert seen > 3, "the bulk part hardly ever kept a gap"
    a.nl.close_gaps()
    n = a.nl.npairs
    assert n == b.nl.npairs
    for name in ("pi", "pj", "pc"):
        assert getattr(a.nl, name)[:n].tobytes() == getattr(b.nl, name)[:n].tobytes(), name
    for name in ("bulk", "end", "cross"):
        assert getattr(a.nl.blocks, name).tobytes() == getattr(b.nl.blocks, name).tobytes(), name


def _twin_lists(n, L, banded, seed, capacity=None, gaps=False):
    """Two equal lists of ``n`` random disks (area fraction ~0.9; ``banded``: half of them
    crowded into the middle fifth of the box height, so that its strips hold most pairs), with
    the exclusions of a chain through the first 64; their positions, radii and a generator.
    The first and last particle of every chunk of the threaded plane search (``CROSS_CHUNK``
    indices) sit in the rows at the sliding plane, so that a chunk's search must start and end
    with them."""
    from chainshear.engine.partition import CROSS_CHUNK

    pos, rad = random_config(n, L, seed)
    rng = np.random.default_rng(seed + 1)
    if banded:
        pos[64: n // 2, 1] = L * (0.4 + 0.2 * rng.random(n // 2 - 64))
    edges = np.r_[np.arange(CROSS_CHUNK, n, CROSS_CHUNK) - 1, np.arange(CROSS_CHUNK, n, CROSS_CHUNK)]
    pos[edges, 1] = rng.uniform(0.0, 1.0, edges.size) % L  # the bottom cell row (cells are >= 2 r_max + skin high)
    prev = np.full(n, -1, dtype=np.int32)
    nxt = np.full(n, -1, dtype=np.int32)
    nxt[:63] = np.arange(1, 64)
    prev[1:64] = np.arange(0, 63)
    one, three = (NeighborList(n, L, L, rad.max(), 1.0, capacity=capacity, excl_prev=prev.copy(),
                               excl_next=nxt.copy(), fast_deviation=0.25, gaps=gaps) for _ in range(2))
    return one, three, pos, rad, rng


def _same_bits(a, b, scratch=True):
    """Every array of two lists that a later step reads, bit for bit (``scratch``: and the
    staleness test's scratch, which is read only right after the test that wrote it)."""
    ta, tb = a.parts, b.parts
    npairs = a.npairs
    assert npairs == b.npairs > 0
    for name in ("counts", "margin", "zone"):
        assert getattr(ta, name).tobytes() == getattr(tb, name).tobytes(), name
    for name in ("pi", "pj", "pc"):
        assert getattr(ta, name)[:npairs].tobytes() == getattr(tb, name)[:npairs].tobytes(), name
    for part in ("blocks", "bulk", "cross") + (("scratch",) if scratch else ()):
        for name, x in getattr(ta, part)._asdict().items():
            if (part, name) in (("blocks", "tally"), ("scratch", "disp")):
                continue  # scratch: written only where a pass does not skip, read only after it
            if name in ("order", "row_at", "indexed"):
                continue  # a reference's row index: built from its rows by the threaded bulk test only
            assert x.tobytes() == getattr(getattr(tb, part), name).tobytes(), f"{part}.{name}"


@pytest.mark.parametrize("banded, gaps", [(False, True), (True, False)], ids=["even-gaps", "banded-closed"])
def test_the_threaded_list_kernels_give_the_one_thread_bits_at_every_refresh(banded, gaps):
    """``try_refresh_threaded`` (the bulk search strip by strip, the plane part's chunk by
    chunk and its sort into blocks unit by unit, at once; engine.partition) keeps the list
    ``try_refresh`` keeps, bit for bit,
    through full rebuilds, plane-part rebuilds, particles joining the plane part and staleness
    tests, on 3 threads: with every strip's pairs in its share of the spare arrays (even), and
    with a strip too crowded for its share (banded: the bulk search falls back to one thread).
    The plane part's chunks fit their shares in both (the fallback: the next test).  The even
    lists keep gaps in their bulk blocks when particles join the plane part (its blocks
    compacted at once on threads), the banded ones close them at once."""
    from chainshear.engine.partition import (ARRANGE_CHUNK, ARRANGE_UNITS, CHECK, CROSS, FULL, try_refresh,
                                             try_refresh_threaded)
    from chainshear.engine.threads import using

    n = 16384
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    one, three, pos, rad, rng = _twin_lists(n, L, banded, seed=4, gaps=gaps)
    seen, zoned, biggest, units, gapped = set(), 0, 0, 0, 0
    strips = three.blocks.first.shape[0] - 1
    for offset, strain, mode in _sheared_walk(pos, rng, L, (one, three)):
        what = _refresh(one, try_refresh, pos, rad, L, offset, strain, mode)
        with using(3):
            assert _refresh(three, try_refresh_threaded, pos, rad, L, offset, strain, mode) == what
        _same_bits(one, three)
        gapped += three.has_gaps
        seen.add(int(what))
        zoned = max(zoned, int(three.zone[:64].sum()))
        if what == FULL:
            biggest = max(biggest, int(np.diff(three.blocks.bulk[: strips + 1]).max()))
        if what != CHECK:
            assert _crowded_chunk(three) < 0, "a chunk outgrew its share: the threaded plane search was not tested"
            units = max(units, -(-int(three.counts[1]) // ARRANGE_CHUNK))
    assert seen == {int(CHECK), int(CROSS), int(FULL)}, f"not every kind of refresh happened: {seen}"
    if not banded:  # (the banded box's plane part is too small for units)
        assert units >= ARRANGE_UNITS, "the plane part's sort into blocks never ran on threads"
    assert zoned > 32, "the chain never joined the plane part"
    assert (gapped > 0) == gaps, "the bulk part kept gaps" if not gaps else "the bulk part never kept a gap"
    stride = three.spare.pi.shape[0] // strips
    if banded:
        assert biggest >= stride, "every strip fitted its share: the fallback was not tested"
    else:
        assert biggest < stride, "a strip outgrew its share: the threaded search was not tested"


def test_the_row_index_is_a_stable_sort_by_row():
    """A reference's row index (what the bulk part's threaded staleness test reads): every
    particle once, by row, in increasing index within each row, with the rows' offsets, for rows
    in long runs broken up as a sheared packing's are, an empty row, and a row at both ends."""
    from chainshear.engine.partition import _reference
    from tests.engine.lists import index_by_rows

    n, nrows = 12000, 37
    rng = np.random.default_rng(3)
    row = np.sort(rng.integers(0, nrows, n)).astype(np.int32)  # long runs of one row ...
    mix = rng.random(n) < 0.4
    row[mix] = rng.integers(0, nrows, int(mix.sum()))  # ... broken up, as a sheared packing's are
    row[row == 5] = 6  # a row without particles
    row[:50] = nrows - 1  # a row whose particles come first and last
    ref = _reference(n, nrows)
    ref.row[:] = row
    index_by_rows(ref, nrows)
    assert ref.indexed[0] == 1
    assert (ref.order == np.argsort(row, kind="stable")).all(), "not a stable sort by row"
    assert (ref.row_at == np.r_[0, np.cumsum(np.bincount(row, minlength=nrows))]).all()


def test_the_bulk_test_row_by_row_and_again_after_particles_join_keeps_the_bits_of_new_full_tests():
    """The bulk part's staleness test on threads (units of rows summed from the row index) and
    its second test after particles join the plane part (``restat``: only the rows that held
    them summed again, from the first test's displacements) keep, bit for bit, the list and the
    tests' scratch of a list whose every bulk test is a new full one (``slack``): on one thread
    (the rows hit sorted from the particles' rows) and on 3 threads (the rows from the row
    index), through full rebuilds, plane-part rebuilds and particles joining the plane part."""
    from numba import njit

    from chainshear.engine import partition as P
    from chainshear.engine.threads import threaded, using

    full_again = njit(nogil=True)(lambda nl, ref, pos, Lx, Ly, offset, strain, moved, nm:
                                  P.slack(nl, ref, pos, Lx, Ly, offset, strain, nl.zone, P.SKIP_MARKED))
    zone_fast_full = threaded(P.zone_fast.py_func, "zone_fast_full_test", loops=False, restat=full_again)
    whole_refresh = threaded(P.try_refresh.py_func, "try_refresh_full_bulk_tests", loops=False,
                             zone_fast=zone_fast_full)
    n = 16384
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    one, three, pos, rad, rng = _twin_lists(n, L, False, seed=6)
    whole = _twin_lists(n, L, False, seed=6)[0]
    again = indexed = 0  # second tests (particles joined the plane part without a full rebuild)
    for offset, strain, mode in _sheared_walk(pos, rng, L, (one, three, whole)):
        before = int(whole.zone.sum())
        what = _refresh(whole, whole_refresh, pos, rad, L, offset, strain, mode)
        assert _refresh(one, P.try_refresh, pos, rad, L, offset, strain, mode) == what
        with using(3):
            assert _refresh(three, P.try_refresh_threaded, pos, rad, L, offset, strain, mode) == what
        _same_bits(one, whole)
        _same_bits(three, whole)
        if what == P.CROSS and int(whole.zone.sum()) > before:
            again += 1
            indexed += int(three.bulk.indexed[0])
            assert one.bulk.indexed[0] == 0, "the one-thread bulk test built a row index"
    assert again >= 2, f"particles joined the plane part {again} times: the second test was not tested"
    assert indexed == again, "the threaded second test did not read the row index"


def _refresh(nl, fn, pos, rad, L, offset, strain, mode):
    """``fn`` (a ``try_refresh`` kernel) on list ``nl``, growing it until the list fits, as
    :meth:`NeighborList.refresh` does; returns what was rebuilt."""
    while True:
        what, need = fn(nl.t, pos, rad, L, L, offset, strain, mode)
        if need <= nl.pi.shape[0]:
            return what
        nl.grow(need)
        mode = what


def _sheared_walk(pos, rng, L, lists, steps=40):
    """Forty steps of a sheared random walk of ``pos`` (in place): the rows near the sliding
    plane sheared, every disk jittered, the first 64 (a "chain") jumping ahead of their rows
    three times so that they join the plane part, a full rebuild at steps 0 and 25.  Yields
    (offset, strain, mode) at each step, with both parts of every list in ``lists`` due for
    their staleness test."""
    from chainshear.engine.partition import CHECK, FULL

    n = pos.shape[0]
    strain = 0.0
    for step in range(steps):
        strain += 0.0005  # the images move 0.14 a step: the plane part goes stale every few steps
        y = pos[:, 1] / L - 0.5
        pos[:, 0] = (pos[:, 0] + 0.0005 * L * y * (np.abs(y) > 0.4) + rng.normal(0, 0.02, n)) % L
        pos[:, 1] = (pos[:, 1] + rng.normal(0, 0.02, n)) % L
        if step in (5, 15, 30):
            pos[:64, 0] = (pos[:64, 0] + 0.8) % L  # the "chain" runs ahead of its rows: it joins the plane part
        for nl in lists:
            nl.parts.margin[:] = -1.0  # test both parts at every step
        yield (strain * L) % L, strain, FULL if step in (0, 25) else CHECK


def test_the_plane_part_rebuild_sorts_only_the_rows_it_searches_and_gets_the_full_sorts_list():
    """A plane-part rebuild sorts into cells only the rows within one row of a zone particle
    (``fill_zone_cells``): through full and plane-part rebuilds, particles joining the plane
    part and staleness tests, the list is bit for bit the one a rebuild sorting every particle
    (``fill_cells``) keeps."""
    from chainshear.engine import partition as P
    from chainshear.engine.threads import threaded

    # the twin must replace the sort where it is called: in the rebuild's sections, not in try_refresh
    before_whole = threaded(P.before_search_parallel, "before_search_whole_sort", wrapper=False,
                            fill_zone_cells=P.fill_cells)
    whole_sort = threaded(P.try_refresh.py_func, "try_refresh_whole_sort", loops=False, before_search=before_whole)
    n = 16384
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    rows, whole, pos, rad, rng = _twin_lists(n, L, False, seed=6)
    ncx, ncy = rows.ncx, rows.ncy
    fewest, zoned = ncy, 0
    for offset, strain, mode in _sheared_walk(pos, rng, L, (rows, whole)):
        what = _refresh(rows, P.try_refresh, pos, rad, L, offset, strain, mode)
        assert _refresh(whole, whole_sort, pos, rad, L, offset, strain, mode) == what
        _same_bits(rows, whole)
        if what == P.CROSS:
            row = np.minimum((pos[:, 1] / (L / ncy)).astype(int), ncy - 1)
            near = np.zeros(ncy, dtype=bool)
            for d in (-1, 0, 1):
                near[(row[rows.zone] + d) % ncy] = True
            per_cell = np.diff(rows.cells.start).reshape(ncy, ncx)
            assert (per_cell[~near] == 0).all(), "a row far from every zone particle was sorted"
            assert per_cell[near].sum() == near[row].sum(), "a particle of a row near the zone is missing"
            fewest = min(fewest, int(near.sum()))
            zoned = max(zoned, int(rows.zone[:64].sum()))
    assert zoned > 32, "the chain never joined the plane part"
    assert fewest < ncy / 4, f"every plane-part rebuild sorted {fewest} of {ncy} rows or more"


def _crowded_chunk(nl):
    """How many pairs the plane part's most crowded search chunk (``CROSS_CHUNK`` particle
    indices) has beyond its share of the threaded search (>= 0: it fell back to one thread)."""
    from chainshear.engine.partition import CROSS_CHUNK

    nb, nc = (int(c) for c in nl.counts)
    nch = -(-nl.zone.shape[0] // CROSS_CHUNK)
    per_chunk = np.bincount(nl.pi[nb: nb + nc] // CROSS_CHUNK, minlength=nch)  # pi: the zone particle searched from
    return int(per_chunk.max()) - (nl.pi.shape[0] - nb) // nch


def test_the_threaded_plane_search_falls_back_to_the_one_thread_bits_when_a_chunk_outgrows_its_share():
    """A list whose capacity leaves the plane part's search little more than its pairs: its
    chunks' shares are then smaller than the most crowded chunk's pairs, and
    ``try_refresh_threaded`` falls back to the one-thread search with the same bits."""
    from chainshear.engine.partition import CROSS, FULL, try_refresh, try_refresh_threaded
    from chainshear.engine.threads import using

    n = 16384
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    probe, _, pos, rad, rng = _twin_lists(n, L, False, seed=5)
    offset, strain = 0.3 * L, 0.3
    what, need = try_refresh(probe.t, pos, rad, L, L, offset, strain, FULL)
    assert need <= probe.pi.shape[0]
    one, three, *_ = _twin_lists(n, L, False, seed=5, capacity=need + 8)
    for mode in (FULL, CROSS):
        what, need = try_refresh(one.t, pos, rad, L, L, offset, strain, mode)
        with using(3):
            assert tuple(try_refresh_threaded(three.t, pos, rad, L, L, offset, strain, mode)) == (what, need)
        assert need <= one.pi.shape[0], "the tight list did not fit"
        _same_bits(one, three)
        assert _crowded_chunk(three) >= 0, "every chunk fitted its share: the fallback was not tested"
        pos[:, 1] = (pos[:, 1] + rng.normal(0, 1e-3, n)) % L  # the plane part again, at moved positions


def _reference_copy(ref):
    """A frozen copy of a list's :class:`Reference` (the list goes on renewing its own)."""
    return type(ref)(*(np.array(x, copy=True) for x in ref))


@pytest.mark.parametrize("chain", [False, True], ids=["no chain", "chain"])
def test_the_plane_rows_test_says_stale_only_where_the_full_test_does_with_its_bits(chain):
    """``plane_stale`` (the plane part's staleness from the four rows at the sliding plane alone)
    is True only where ``slack`` over every particle is negative, and the rows' means, counts and
    deviations it uses are ``slack``'s, bit for bit; tested on references aged 0-40 steps of
    a sheared run (the list renews its own before they go stale), where the full test both
    passes and fails, and the rows' test finds most of the failures."""
    from chainshear.engine.partition import EDGE_ROWS
    from tests.engine.lists import plane_and_full_tests

    scene = Scene(n_particles=4096, protocol=Protocol(rate=0.05, strain=3.0))
    if chain:
        scene = scene.replace(chains=Chains(count=1, length=64))
    sim = ShearedPacking(scene, prepare(scene))
    sim.ready()
    sim.advance(400)
    nl = sim.nl
    ncy = nl.ncy
    rows = np.r_[np.arange(EDGE_ROWS), np.arange(ncy - EDGE_ROWS, ncy)]
    mean, count, dev = np.empty((2 * EDGE_ROWS, 2)), np.empty(2 * EDGE_ROWS), np.empty(2 * EDGE_ROWS)
    fired = failed = passed = 0
    for step in range(400):
        if step % 40 == 0:
            ref = _reference_copy(nl.cross)
        sim.advance(1)
        stale, least = plane_and_full_tests(nl.t, ref, sim.pos, sim.Lx, sim.Ly, sim.offset(),
                                            sim.strain_at(sim.step), mean, count, dev)
        sc = nl.scratch
        assert count.tobytes() == sc.row_cnt[rows].tobytes()
        assert mean.tobytes() == sc.row_sum[rows].tobytes() and dev.tobytes() == sc.row_dev[rows].tobytes()
        if stale:
            assert least < 0.0, f"step {step}: the rows' test said stale, the full test {least}"
        fired += stale
        failed += least < 0.0
        passed += least >= 0.0
    assert passed >= 40 and failed >= 40, (passed, failed)
    assert fired >= 0.9 * failed, f"the rows' test found {fired} of {failed} failures"


def test_the_plane_rows_test_keeps_the_bits_of_the_full_test_alone():
    """A list whose plane part is always tested over every particle (``plane_stale`` replaced by
    a test that never tells) keeps, bit for bit, the list ``try_refresh`` keeps, through full
    and plane-part rebuilds, particles joining the plane part and staleness tests; and the
    rows' test decided some of those rebuilds."""
    from numba import njit

    from chainshear.engine import partition as P
    from chainshear.engine.threads import threaded

    @njit(nogil=True)
    def never(nl, ref, pos, Lx, Ly, offset, strain):
        return False

    full_test = threaded(P.try_refresh.py_func, "try_refresh_full_test", loops=False, plane_stale=never)
    stale_now = njit(lambda nl, pos, Lx, Ly, offset, strain: P.plane_stale(nl, nl.cross, pos, Lx, Ly, offset, strain))
    n = 16384
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    rows, whole, pos, rad, rng = _twin_lists(n, L, False, seed=8)
    decided = 0
    for offset, strain, mode in _sheared_walk(pos, rng, L, (rows, whole)):
        early = mode == P.CHECK and rows.npairs > 0 and stale_now(rows.t, pos, L, L, offset, strain)
        what = _refresh(rows, P.try_refresh, pos, rad, L, offset, strain, mode)
        assert _refresh(whole, full_test, pos, rad, L, offset, strain, mode) == what
        _same_bits(rows, whole, scratch=False)  # slack's scratch: unwritten where the rows' test decided
        if early:
            assert what != P.CHECK
            decided += what == P.CROSS
    assert decided >= 5, f"the rows' test decided {decided} plane-part rebuilds"


def test_the_sort_into_blocks_is_a_stable_sort_by_block_on_any_number_of_threads():
    """``arrange`` and its threaded twin (the pairs in units of ``ARRANGE_CHUNK`` at once) move
    pairs into their blocks in their given order within each block -- numpy's stable sort by
    the block of ``_block_of``'s rule -- with the blocks' offsets, bit for bit on 1 and 3
    threads, for every pair of a list shuffled (~60 units, each pair in a unit that starts
    and ends off a block boundary), a twentieth of the particles' strips moved at random so
    that many pairs fit no block."""
    from chainshear.engine.partition import ARRANGE_CHUNK, ARRANGE_UNITS, FULL, try_refresh
    from chainshear.engine.threads import using
    from tests.engine.lists import sort_into_blocks

    n = 16384
    L = float(np.sqrt(n * np.pi * 1.2 ** 2 / 0.9))
    nl, _, pos, rad, rng = _twin_lists(n, L, False, seed=10)
    assert _refresh(nl, try_refresh, pos, rad, L, 0.3 * L, 0.3, FULL) == FULL
    total = nl.npairs
    assert -(-total // ARRANGE_CHUNK) >= 4 * ARRANGE_UNITS
    perm = rng.permutation(total)
    given = [x[:total][perm].copy() for x in (nl.pi, nl.pj, nl.pc)]
    label, seg = nl.blocks.label, nl.blocks.cross
    nb = seg.shape[0] - 2
    moved = rng.choice(n, n // 20, replace=False)  # strips moved far: their pairs fit no block (the rest)
    label[moved] = rng.integers(0, nb, moved.size)
    a, b = label[given[0]].astype(np.int64), label[given[1]].astype(np.int64)
    d = (b - a) % nb
    block = np.where(d <= 1, a, np.where(d == nb - 1, b, nb))
    order = np.argsort(block, kind="stable")
    offsets = np.r_[0, np.cumsum(np.bincount(block, minlength=nb + 1))]
    assert (np.diff(offsets) > 0).sum() > nb // 2, "too few blocks hold pairs to test the sort"
    assert offsets[-1] - offsets[-2] > 100, "too few pairs fit no block"
    for threaded, threads in ((False, 1), (True, 1), (True, 3)):
        for src, x in zip(nl.spare, given):
            src[:total] = x
        for x in (nl.pi, nl.pj, nl.pc):
            x[:total] = -1
        seg[:] = -1
        with using(threads):
            sort_into_blocks(nl.t, 0, total, threaded)
        for name, x, y in zip(("pi", "pj", "pc"), (nl.pi, nl.pj, nl.pc), given):
            assert x[:total].tobytes() == y[order].tobytes(), (name, threaded, threads)
        assert seg.tolist() == offsets.tolist(), (threaded, threads)
