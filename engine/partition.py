"""Partition: Verlet neighbour lists built from a cell grid, under Lees-Edwards boundaries.

The list holds each pair whose distance is below r_i + r_j + reach + skin exactly once (reach:
how far beyond contact the scene's force terms act, 0 for the paper's repulsive contacts), in pair arrays
``pi``, ``pj`` whose order depends only on the positions and the list's history (by block, then
by i, then by cell; see "Blocks" below), in two parts:
the bulk and the rows at the sliding plane, rebuilt separately (see :func:`try_refresh`).  Cells are at
least 2 r_max + skin + reach wide, so a particle's partners lie in the 3 x 3 cells around it; for the
rows across the sliding plane the three columns are centred on x -/+ offset instead of x.

When to rebuild ("local-frame skin check").  The usual test, rebuild when twice the largest
displacement exceeds the skin, is hopeless for boundary-driven shear: particles next to the
sliding plane move at +-rate*Ly/2 while their neighbours move with them.  What matters is the
change of each pair's separation.  We split the box into the cell rows; d_i is the displacement
of particle i since the build, a_r the mean displacement of row r and D_r the largest deviation
|d_i - a_r| in row r.  A pair that was not listed needs its separation to change by more than
max(skin, g*h - 2 r_max - reach) to come into range, where g is the number of whole rows between the
two particles' rows and h the row height; the change is at most D_a + D_b + |a_a - a_b| (plus
the offset change for pairs across the sliding plane).  The list is rebuilt when any row pair
violates that -- a rigorous test that lets band particles travel far between rebuilds.  What
makes the sliding-plane part stale is mostly the slip across the plane itself, so its test first
looks at the four rows at the plane alone (:func:`plane_stale`: the same terms, the same bits,
from ~2 % of the particles at N = 65536) and runs over every particle only when those rows
cannot tell.

Blocks: sums that threads may share, with the same bits on any number of threads.  The cell
rows are grouped into strips of ``block_rows`` rows, an even number of strips (or one), fixed by
the geometry and the scene.  Each particle carries the strip its cell was in when its pairs
were searched (:class:`Blocks` ``label``), and a pair belongs to block b, the lower strip of its
two particles (which are in the same or neighbouring strips: the search looks one row away at
most), so that block b writes only particles of strips b and b + 1.  Blocks of one colour (even
b, then odd b) therefore write disjoint particles and may run at once (on threads an odd block
starts as soon as the two even blocks beside it are done, with no barrier between the colours:
:func:`engine.integrate._pair_forces`); a pair whose particles ended
up farther apart (possible only in the plane part, whose strips are set again at each of its
rebuilds) is summed after all blocks, alone.  Every particle's force is then summed in one order
-- its even block's pairs, its odd block's, the rest, each in list order -- whether one thread
runs the blocks or sixteen.  The bulk search visits the particles strip by strip
(:func:`group`), so its pairs come out block by block; the plane part's search writes to
``nl.spare``, and :func:`arrange` sorts those pairs into ``pi``/``pj``/``pc`` block by block,
stably, after each of its rebuilds.  When particles join the plane part (:func:`zone_fast`),
only the bulk blocks that hold their pairs drop them, each in place, leaving a gap at its end
(``Blocks.end``; a list with ``gaps``, the default a scene gets when its one pair term is
summed by blocks): no pair moves to another block or changes its order within one, and the
pairs after the first dropped one are not all moved.  A reader of the whole list (an
observable, a second pair term) gets it with the gaps closed (:func:`close_gaps`).

Threads.  :func:`try_refresh_threaded` is :func:`try_refresh` calling the threaded twins
(engine.threads) of :func:`build_parallel` and :func:`build_cross_parallel`: the bulk search
with its strips searched at once, each into its own share of ``nl.spare``, then copied into
``pi``/``pj``/``pc`` in strip order -- the pairs :func:`build` writes, in its order -- and the
plane part's search by chunks of ``CROSS_CHUNK`` particle indices at once, each into its own
share of ``pi``/``pj``/``pc`` past the bulk pairs, then copied into ``nl.spare`` in chunk order
-- the pairs :func:`build_cross` writes, in its order.  Before the searches, the cell sort (with
the strip labels) and the references write disjoint arrays and run at once, as sections
(:func:`before_search_parallel`), then the bulk blocks that drop pairs are compacted at once
(:func:`compact_bulk_parallel`), and the plane part's sort into blocks runs by units of pairs
at once (:func:`arrange_parallel`; integer counts, the same list).  The strips, the chunks,
the shares' copies, the sections and the blocks are handed out as they are claimed
(:mod:`engine.threads`): each is done once, by whichever thread takes it.  The sections'
passes and the staleness tests stay on one thread (threaded twins of the per-particle passes
were measured slower or no faster: docs/measured/threads.md).

State travels as one named structure, :class:`NListRef` (a numba ``structref``: one pointer to
the scalars and the named tuples of arrays of :class:`NList`; the arrays are mutated in place).
Every caller keeps the list valid the same way: ``try_refresh(nl, pos, rad, Lx, Ly, offset, strain, mode)`` (and, from Python,
:meth:`NeighborList.refresh`, which grows the list until it fits).  Lengths are in small-disk
radii; ``pos`` is (N, 2), ``rad`` (N,).
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange
from numba.core import types as nbtypes
from numba.experimental import structref

from .space import displacement
from .threads import TWINS, claim, clear, members, threaded, unit

#: what :func:`try_refresh` does / did: test only, rebuild the sliding-plane part, rebuild everything.
#: numpy integers, not Python ints: numba types a Python int constant as a literal and compiles a
#: separate specialisation of ``try_refresh`` for every literal mode a caller passes (three per kernel
#: set, ~1.6 s of a first run's compilation each); an ``int64`` constant shares one.
CHECK, CROSS, FULL = np.int64(0), np.int64(1), np.int64(2)
# Kernels that only other kernels call (fill_cells, fill_zone_cells, build, build_cross, set_reference, slack,
# zone_fast) are compiled without numba's CPython wrapper (``no_cpython_wrapper=True``): the
# wrapper unboxes every array of the ``NList`` argument from Python objects, and for a structure
# of ~30 arrays that code roughly doubled each kernel's compile time.  Calling one of them from
# Python raises a TypeError; call :func:`try_refresh` instead (tests: tests/engine/lists.py).
#: :func:`slack`'s ``use_skip``, as numpy booleans for the same reason
SKIP_MARKED, SKIP_NONE = np.bool_(True), np.bool_(False)
#: :func:`set_labels`'s ``only_zone`` and :func:`build`'s first index, for the same reason (a
#: literal ``True``/``False`` gave set_labels two specialisations, and every argument type a
#: caller passes is the one :func:`ahead` compiles)
ONLY_ZONE, EVERY_PARTICLE = np.bool_(True), np.bool_(False)
FROM_START = np.int64(0)

#: positions, cell rows and strain at a build: the origin of the skin check; edge (N,) the
#: particles (increasing index) whose row is one of the four at the sliding plane (rows 0, 1,
#: ncy - 2, ncy - 1), nedge (1,) how many: what :func:`plane_stale` reads instead of every particle;
#: order (N,) the particles by row (increasing index within each), row r holding
#: order[row_at[r]:row_at[r + 1]] (row_at (ncy + 1,)), valid while indexed[0] is 1: what the bulk
#: part's threaded test reads (:func:`bulk_slack_parallel`; built by its first call after a build)
Reference = namedtuple("Reference", ["pos", "row", "strain", "edge", "nedge", "order", "row_at", "indexed"])
#: scratch arrays of the skin check: per-row mean displacement (rows, 2), count (rows,),
#: largest deviation (rows,), and each particle's displacement (N, 2)
Scratch = namedtuple("Scratch", ["row_sum", "row_cnt", "row_dev", "disp"])
#: the neighbour list.  skin, r_max [length]; reach [length]: how far beyond contact (r_i + r_j)
#: the declared force terms act (0 for repulsive contacts; ``Term.reach``), so a pair is listed
#: while closer than r_i + r_j + reach + skin; ncx, ncy cells; plane_rows cell rows per side of
#: the sliding plane in the often-rebuilt part; fast: a bulk particle deviating from its row by
#: more than fast x skin joins that part when the bulk goes stale (0: never; :func:`zone_fast`);
#: cells: the particles sorted by cell (:class:`Cells`); zone (N,) particles of that part; pi,
#: pj (capacity,) pairs; pc (capacity,) each pair's contact distance r_i + r_j [length], written
#: by the search (the contact loop then reads one array in order
#: instead of gathering two radii: ~13% of its time); counts [bulk pairs, cross pairs] (-1: must
#: be rebuilt); bulk/cross: :class:`Reference` of each part; margin (2,) each part's remaining
#: slack [length]; excl_prev, excl_next (N,) bonded partners left out of the list (-1: none), or
#: None when nothing is excluded; spare: :class:`Pairs` the plane part's search writes into,
#: which :func:`arrange` then sorts into ``pi``/``pj``/``pc`` by block; blocks: :class:`Blocks`;
#: gaps (bool): the bulk part may keep a gap at the end of each block when particles join the
#: plane part (only the blocks holding their pairs are compacted, :func:`compact_bulk`), for a
#: list whose pairs only the block-by-block pair term reads; else every such event closes the
#: gaps at once, so that ``pi[:counts[0] + counts[1]]`` always holds every pair once.
NList = namedtuple("NList", ["skin", "r_max", "reach", "ncx", "ncy", "plane_rows", "fast", "cells", "zone", "pi", "pj", "pc",
                             "counts", "bulk", "cross", "margin", "scratch", "excl_prev", "excl_next", "spare",
                             "blocks", "gaps"])


@structref.register
class NListType(nbtypes.StructRef):
    """numba's type of :class:`NListRef` (fields: those of :class:`NList`)."""

    def preprocess_fields(self, fields):
        return tuple((name, nbtypes.unliteral(t)) for name, t in fields)


class NListRef(structref.StructRefProxy):
    """The list as the kernels take it: a numba ``structref`` holding the fields of
    :class:`NList` (the same arrays), passed to a kernel as one pointer.  Why not the
    namedtuple itself: numba passes a tuple by value, every one of its ~40 arrays unpacked into
    arguments at every call, and a kernel taking it compiled ~7x slower (a loop over one of
    its arrays: 1.3 s against 0.18 s); the list's kernels are most of a first run's compile.
    Python reads the arrays from :attr:`NeighborList.parts`; this proxy exposes no attributes."""


structref.define_proxy(NListRef, NListType, NList._fields)


@njit(cache=True)
def _as_ref(skin, r_max, reach, ncx, ncy, plane_rows, fast, cells, zone, pi, pj, pc, counts, bulk, cross, margin,
            scratch, excl_prev, excl_next, spare, blocks, gaps):
    """An :class:`NListRef` of these fields (compiled once and cached, unlike the proxy's own
    constructor, which numba compiles afresh in every process)."""
    return NListRef(skin, r_max, reach, ncx, ncy, plane_rows, fast, cells, zone, pi, pj, pc, counts, bulk, cross,
                    margin, scratch, excl_prev, excl_next, spare, blocks, gaps)


#: pair arrays: pi, pj (capacity,) int32, pc (capacity,) contact distances [length]
Pairs = namedtuple("Pairs", ["pi", "pj", "pc"])

#: the decomposition of the pairs into blocks that threads may sum at once (see "Blocks" in
#: the module docstring).  strip (ncy,) the strip of each cell row; label (N,) each particle's
#: strip, set when its pairs were searched; bulk, cross (blocks + 2,) offsets into ``pi``: block
#: b's pairs of the bulk part are pi[bulk[b]:end[b]] (of the plane part pi[cross[b]:cross[b + 1]]),
#: and slot ``blocks`` holds the pairs that fit no block, summed last, alone; end (blocks + 1,)
#: where each bulk block's pairs end: slots end[b] .. bulk[b + 1] - 1 are a gap, the pairs a
#: block dropped when particles joined the plane part (:func:`compact_bulk`; none after a full
#: build, and none in a list without ``gaps``); hit (blocks + 1,) scratch: the bulk blocks that
#: hold pairs of the particles that just joined (:func:`zone_fast`); tally (blocks + 1,)
#: scratch of :func:`group`; members (N,) the particles grouped by strip (increasing index
#: within each), strip s holding members[first[s]:first[s + 1]]: the order of the bulk search
#: (:func:`group`; a new list has every particle in strip 0).
Blocks = namedtuple("Blocks", ["strip", "label", "bulk", "cross", "end", "hit", "tally", "members", "first"])


def n_blocks(ncy, block_rows):
    """Blocks of a list with ``ncy`` cell rows, strips of ``block_rows`` rows: an even number
    (the two colours alternate around the periodic box), or 1 when fewer than two strips fit.
    Fixed by the geometry and the scene, never by the machine: the sums, and so every result
    bit, are the same whatever the number of threads."""
    k = ncy // block_rows
    return 1 if k < 2 else k - k % 2


def _blocks(n, ncy, block_rows):
    nb = n_blocks(ncy, block_rows)
    strip = np.minimum(np.arange(ncy) // block_rows, nb - 1).astype(np.int32)
    i64 = np.int64
    return Blocks(strip, np.zeros(n, dtype=np.int32), np.zeros(nb + 2, dtype=i64), np.zeros(nb + 2, dtype=i64),
                  np.zeros(nb + 1, dtype=i64), np.zeros(nb + 1, dtype=np.bool_), np.zeros(nb + 1, dtype=i64),
                  np.arange(n, dtype=np.int32), np.array([0] + [n] * nb, dtype=i64))


#: the particles sorted by cell (a stable counting sort: increasing index within each cell), with
#: contiguous copies of what the pair search reads, so that its inner loop streams through
#: memory instead of chasing a linked list.  start (cells + 1,): cell c holds sorted slots
#: start[c] .. start[c + 1] - 1; cursor (cells,) scratch; cell (N,) each particle's cell;
#: order (N,) the particle in each slot; rank (N,) each particle's slot; x, y, r (N,) position
#: and radius per slot [length]; skip (N,) per slot: left out of the bulk search (the zone).
Cells = namedtuple("Cells", ["start", "cursor", "cell", "order", "rank", "x", "y", "r", "skip"])


def _cells(n, ncells):
    i32 = np.int32
    return Cells(np.zeros(ncells + 1, dtype=i32), np.zeros(ncells, dtype=i32), np.zeros(n, dtype=i32),
                 np.zeros(n, dtype=i32), np.zeros(n, dtype=i32), np.zeros(n), np.zeros(n), np.zeros(n),
                 np.zeros(n, dtype=np.bool_))


def grid_shape(Lx, Ly, r_max, skin, reach=0.0):
    """Number of cells (ncx, ncy) for the list cut-off 2 r_max + skin + reach; both must be >= 3."""
    rc = 2.0 * r_max + skin + reach
    return int(math.floor(Lx / rc)), int(math.floor(Ly / rc))


def _pairs(cap):
    return Pairs(np.empty(cap, dtype=np.int32), np.empty(cap, dtype=np.int32), np.empty(cap))


def _reference(n, ncy):
    return Reference(np.zeros((n, 2)), np.zeros(n, dtype=np.int32), np.zeros(1), np.zeros(n, dtype=np.int32),
                     np.zeros(1, dtype=np.int64), np.zeros(n, dtype=np.int32), np.zeros(ncy + 1, dtype=np.int64),
                     np.zeros(1, dtype=np.int64))


def set_edges(ref, ncy):
    """``ref.edge``/``ref.nedge`` from ``ref.row``, as :func:`set_reference` writes them (for a
    reference restored from a checkpoint, which holds the rows only)."""
    row = ref.row
    idx = np.flatnonzero((row < EDGE_ROWS) | (row >= ncy - EDGE_ROWS))
    ref.edge[: idx.size] = idx
    ref.nedge[0] = idx.size
    ref.indexed[0] = 0  # the rows changed: the row index is built again when a test needs it


def _new_parts(n, Lx, Ly, r_max, skin, capacity=None, plane_rows=2, excl_prev=None, excl_next=None,
               fast_deviation=0.0, block_rows=2, reach=0.0, gaps=False):
    """A new list's :class:`NList` (the arguments as :class:`NeighborList`'s)."""
    ncx, ncy = grid_shape(Lx, Ly, r_max, skin, reach)
    if ncx < 3 or ncy < 3:
        raise ValueError("box too small for the neighbour-list cut-off")
    cap = capacity or max(64, int(12 * n))
    if excl_prev is None:
        # no bonded exclusions: -1 for every particle, never None, so that every scene's list
        # has one type and its kernels compile once, whatever the scene's force terms (a
        # chain-free and a chain scene shared none of them: ~13 s of a first run each).  The
        # two loads per particle this costs are outside the candidate loops; the pairs, and so
        # every result, are the same bits.
        excl_prev = np.full(n, -1, dtype=np.int32)
        excl_next = np.full(n, -1, dtype=np.int32)
    return NList(
        skin=float(skin), r_max=float(r_max), reach=float(reach), ncx=ncx, ncy=ncy, plane_rows=int(min(plane_rows, ncy // 3)),
        fast=float(fast_deviation),
        cells=_cells(n, ncx * ncy),
        zone=np.zeros(n, dtype=np.bool_), pi=np.empty(cap, dtype=np.int32), pj=np.empty(cap, dtype=np.int32),
        pc=np.empty(cap), counts=np.array([-1, 0], dtype=np.int64), bulk=_reference(n, ncy), cross=_reference(n, ncy),
        margin=np.full(2, -1.0),
        scratch=Scratch(np.zeros((ncy, 2)), np.zeros(ncy), np.zeros(ncy), np.zeros((n, 2))),
        excl_prev=excl_prev, excl_next=excl_next, spare=_pairs(cap), blocks=_blocks(n, ncy, block_rows),
        gaps=np.bool_(gaps))


class NeighborList:
    """Python owner of a list: creation, growth and checkpoints.  No jitted code inside; the
    kernels take ``self.t`` (an :class:`NListRef`), Python reads ``self.parts`` (the
    :class:`NList` of the same arrays), and attribute reads fall through to it (``nl.pi``,
    ``nl.counts``, ...).  ``npairs`` is -1 when the list must be rebuilt."""

    def __init__(self, n, Lx, Ly, r_max, skin, capacity=None, plane_rows=2, excl_prev=None, excl_next=None,
                 fast_deviation=0.0, block_rows=2, reach=0.0, gaps=False):
        self._set(_new_parts(n, Lx, Ly, r_max, skin, capacity, plane_rows, excl_prev, excl_next, fast_deviation,
                             block_rows, reach, gaps))

    def _set(self, parts):
        self.parts = parts
        self.t = _as_ref(*parts)

    def __getattr__(self, name):
        return getattr(self.__dict__["parts"], name)

    @property
    def npairs(self):
        """Pairs in the list (bulk + cross), or -1 when it must be rebuilt."""
        c = self.parts.counts
        return -1 if c[0] < 0 else int(c[0] + c[1])

    def invalidate(self):
        """Force a full rebuild at the next refresh."""
        self.parts.counts[0] = -1

    def grow(self, needed):
        """Larger pair arrays, keeping the pairs (a rebuild at the same state refills them)."""
        cap = int(needed * 1.3) + 64
        pi = np.empty(cap, dtype=np.int32)
        pj = np.empty(cap, dtype=np.int32)
        pc = np.empty(cap)
        t = self.parts
        pi[: t.pi.shape[0]] = t.pi[: cap]
        pj[: t.pj.shape[0]] = t.pj[: cap]
        pc[: t.pc.shape[0]] = t.pc[: cap]
        self._set(t._replace(pi=pi, pj=pj, pc=pc, spare=_pairs(cap)))

    def refresh(self, pos, rad, Lx, Ly, offset, strain, mode):
        """Run :func:`try_refresh`, growing the arrays until the list fits; returns what it
        rebuilt (CHECK, CROSS or FULL)."""
        while True:
            what, need = try_refresh(self.t, pos, rad, Lx, Ly, offset, strain, mode)
            if need <= self.parts.pi.shape[0]:
                return what
            self.grow(need)
            mode = what

    def state(self):
        """Arrays needed to continue bit-for-bit from a checkpoint."""
        t = self.parts
        n = max(self.npairs, 0)
        st = {"nl_pi": t.pi[:n].copy(), "nl_pj": t.pj[:n].copy(), "nl_pc": t.pc[:n].copy(),
              "nl_capacity": np.array(t.pi.shape[0])}
        for key, arr in self._state_arrays().items():
            st[f"nl_{key}"] = arr.copy()
        return st

    def _state_arrays(self):
        t = self.parts
        return {"zone": t.zone, "ref_pos": t.bulk.pos, "ref_row": t.bulk.row, "ref_strain": t.bulk.strain,
                "cref_pos": t.cross.pos, "cref_row": t.cross.row, "cref_strain": t.cross.strain,
                "counts": t.counts, "margin": t.margin, "label": t.blocks.label, "bulk_at": t.blocks.bulk,
                "cross_at": t.blocks.cross, "bulk_end": t.blocks.end}

    @property
    def has_gaps(self):
        """Whether a bulk block ends before the next one starts (:class:`Blocks` ``end``)."""
        b = self.parts.blocks
        return self.npairs >= 0 and not np.array_equal(b.end, b.bulk[1:])

    def pairs(self):
        """(pi, pj, pc) of every listed pair once, in list order (the bulk blocks without their
        gaps, then the plane part): views when there is no gap, else copies."""
        t, n = self.parts, max(self.npairs, 0)
        if not self.has_gaps:
            return t.pi[:n], t.pj[:n], t.pc[:n]
        b = t.blocks
        runs = [np.arange(lo, hi) for lo, hi in zip(b.bulk[:-1], b.end)] + [np.arange(b.bulk[-1], n)]
        at = np.concatenate(runs)
        return t.pi[at], t.pj[at], t.pc[at]

    def close_gaps(self):
        """Move the pairs down over the bulk part's gaps (:func:`close_gaps`), so that
        ``pi[:npairs]`` holds every pair once, in the order the blocks sum them: what a reader
        of the whole list (an observable, a second pair term) needs.  Changes no pair's order
        within its block, so no force bit."""
        if self.has_gaps:
            close_gaps(self.t, WITH_PLANE)

    def restore(self, st):
        cap = int(st["nl_capacity"])
        if cap != self.parts.pi.shape[0]:  # same capacity as the saved run: overflows recur at the same steps
            self._set(self.parts._replace(pi=np.empty(cap, dtype=np.int32), pj=np.empty(cap, dtype=np.int32),
                                          pc=np.empty(cap), spare=_pairs(cap)))
        for key, arr in self._state_arrays().items():
            if key == "bulk_end" and f"nl_{key}" not in st:  # a checkpoint from before the gaps: none
                arr[...] = st["nl_bulk_at"][1:]
                continue
            arr[...] = st[f"nl_{key}"]
        for ref in (self.parts.bulk, self.parts.cross):  # the rows at the plane's particles, from the rows
            set_edges(ref, self.parts.ncy)
        n = max(self.npairs, 0)
        self.parts.pi[:n] = st["nl_pi"]
        self.parts.pj[:n] = st["nl_pj"]
        self.parts.pc[:n] = st["nl_pc"]


@njit(cache=True, nogil=True, inline="always")
def _place(cells, pos, rad):
    """The counting sort's last pass: each particle with a cell (``cell`` >= 0) into the next
    free slot of its cell (from ``cursor``), in increasing index, with its position and radius."""
    _, cursor, cell, order, rank, sx, sy, sr, _ = cells
    for i in range(pos.shape[0]):
        c = cell[i]
        if c < 0:
            continue
        m = cursor[c]
        cursor[c] = m + 1
        order[m] = i
        rank[i] = m
        sx[m] = pos[i, 0]
        sy[m] = pos[i, 1]
        sr[m] = rad[i]


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def fill_cells(nl, pos, rad, Lx, Ly):
    """Sort the particles by cell (:class:`Cells`): stable, so each cell lists its particles in
    increasing index order -- the order the pair search, and so the pair list, depends on."""
    ncx, ncy = nl.ncx, nl.ncy
    start, cursor, cell = nl.cells.start, nl.cells.cursor, nl.cells.cell
    cw = Lx / ncx
    ch = Ly / ncy
    ncells = ncx * ncy
    start[:] = 0
    n = pos.shape[0]
    for i in range(n):
        cx = min(int(pos[i, 0] / cw), ncx - 1)
        cy = min(int(pos[i, 1] / ch), ncy - 1)
        c = cy * ncx + cx
        cell[i] = c
        start[c + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
        cursor[c] = start[c]
    _place(nl.cells, pos, rad)


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def fill_zone_cells(nl, pos, rad, Lx, Ly):
    """:func:`fill_cells` for the plane part's search alone (a ``CROSS`` rebuild): only the cell
    rows within one row of a zone particle are filled, each of their cells with the particles
    :func:`fill_cells` puts there, in the same order; the other cells are left empty (their
    particles' ``cell`` is -1).  What :func:`build_cross` and :func:`set_labels` (``only_zone``)
    read is therefore what :func:`fill_cells` gives them -- the same pairs in the same order --
    while the sort moves only the few rows at the sliding plane (and those of particles that
    joined the plane part) instead of every particle."""
    ncx, ncy = nl.ncx, nl.ncy
    start, cursor, cell = nl.cells.start, nl.cells.cursor, nl.cells.cell
    zone = nl.zone
    cw = Lx / ncx
    ch = Ly / ncy
    n = pos.shape[0]
    for i in range(n):  # each particle's row first (as build_cross computes it): a loop without branches
        cell[i] = min(int(pos[i, 1] / ch), ncy - 1)
    near = np.zeros(ncy, dtype=np.bool_)
    for i in range(n):
        if zone[i]:
            cy = cell[i]
            near[cy] = True
            near[cy - 1 if cy > 0 else ncy - 1] = True
            near[cy + 1 if cy < ncy - 1 else 0] = True
    start[:] = 0
    for i in range(n):
        cy = cell[i]
        c = -1
        if near[cy]:
            c = cy * ncx + min(int(pos[i, 0] / cw), ncx - 1)
            start[c + 1] += 1
        cell[i] = c
    for r in range(ncy):  # the slots' offsets; a row far from the zone holds none
        c0 = r * ncx
        if near[r]:
            for c in range(c0, c0 + ncx):
                start[c + 1] += start[c]
                cursor[c] = start[c]
        else:
            start[c0 + 1: c0 + ncx + 1] = start[c0]
    _place(nl.cells, pos, rad)


@njit(cache=True, nogil=True, inline="always")
def _wrap_col(col, ncx):
    """A column index folded into 0 .. ncx - 1 (Python's modulo, without an integer division)."""
    while col < 0:
        col += ncx
    while col >= ncx:
        col -= ncx
    return col


@njit(cache=True, nogil=True, inline="always")
def _exclusions(excl_prev, excl_next, i):
    """Particle i's bonded partners left out of the list, or (-1, -1).  ``excl_prev`` is an
    *argument* of the callers, so numba prunes the loads when it is None."""
    if excl_prev is not None:
        return excl_prev[i], excl_next[i]
    return -1, -1


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def build(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, start):
    """Write, from index ``start`` of ``pi``/``pj``/``pc``, every pair closer than r_i + r_j +
    skin between particles not marked in ``skip`` (None: all), each pair once; cells must be
    sorted (:func:`fill_cells`) and the particles grouped by strip (:func:`group`).  Returns the
    number of pairs written or, past the arrays' capacity, counted; the blocks' offsets go to
    ``nl.blocks.bulk``.  Bonded partners (``excl_prev``/``excl_next``, the list's exclusions, or
    None) are left out.  The strips one after the other (:func:`_strip_pairs`); on threads,
    :func:`build_parallel` gives the same bits."""
    pi, pj, pc = nl.pi, nl.pj, nl.pc
    seg = nl.blocks.bulk
    nstrips = nl.blocks.first.shape[0] - 1
    last = pi.shape[0] - 1  # past the capacity every write lands here; the count goes on
    _skip_slots(nl, skip, pos.shape[0])
    lohi = np.empty(10, dtype=np.int64)
    count = start
    for st in range(nstrips):
        seg[st] = count
        count = _strip_pairs(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, st, count, last, pi, pj, pc,
                             lohi)
    seg[nstrips] = count  # the bulk search leaves no pair to the serial rest
    seg[nstrips + 1] = count
    _no_gaps(nl.blocks)
    return count - start


@njit(cache=True, nogil=True, inline="always")
def _no_gaps(blk):
    """Every bulk block ending where the next starts (after a full build)."""
    end, seg = blk.end, blk.bulk
    for b in range(end.shape[0]):
        end[b] = seg[b + 1]


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def _skip_slots(nl, skip, n):
    """``skip`` per cell slot (``nl.cells.skip``), for the search's inner loop."""
    if skip is not None:
        sskip, order = nl.cells.skip, nl.cells.order
        for m in range(n):
            sskip[m] = skip[order[m]]


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def _strip_pairs(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, st, count, last, pi, pj, pc, lohi):
    """The bulk search of strip ``st``'s particles (:func:`build`), writing its pairs into
    ``pi``/``pj``/``pc`` from index ``count``, every write past ``last`` at ``last``; returns the
    count after them.  ``lohi`` (10,) scratch.

    Half stencil: from particle i, the later particles of its own cell, the next cell in its
    row, and the three cells of the row above -- for the top row, the bottom row seen through
    the sliding plane, i.e. the columns around x_i - offset.  Needs ncx, ncy >= 3.  Pairs come
    by i (so j is in i's strip or the next one: the pair is in i's block), then by the stencil
    cell, then by j within the cell."""
    # the list's arrays as locals: the hot loop then touches no tuple fields
    ncx, ncy, cells = nl.ncx, nl.ncy, nl.cells
    members, first = nl.blocks.members, nl.blocks.first
    cstart, cell, rank, sskip, order = cells.start, cells.cell, cells.rank, cells.skip, cells.order
    sx, sy, sr = cells.x, cells.y, cells.r
    skin = nl.skin + nl.reach  # the listing distance beyond contact (reach 0: the skin, bit for bit)
    cw = Lx / ncx
    # with 4+ cells a way, a partner in a neighbouring cell (not across a boundary) is at most
    # two cells, <= half the box, away: the minimum image is the direct vector, bit for bit
    interior = ncx >= 4 and ncy >= 4
    lo = lohi[:5]  # the stencil's slot ranges, adjacent ones merged
    hi = lohi[5:]
    for slot in range(first[st], first[st + 1]):
        i = members[slot]
        if skip is not None:
            if skip[i]:
                continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        e0, e1 = _exclusions(excl_prev, excl_next, i)
        ci = cell[i]  # the cell fill_cells put it in
        cy = ci // ncx
        cx = ci - cy * ncx
        nr = 0
        wraps = not interior  # whether any stencil cell lies across a periodic boundary
        for k in range(5):
            if k == 0:
                m0 = rank[i] + 1
                m1 = cstart[ci + 1]
            else:
                if k == 1:
                    col = cx + 1
                    wraps |= col >= ncx
                    c = cy * ncx + _wrap_col(col, ncx)
                else:
                    row = cy + 1
                    xs = xi
                    if row >= ncy:
                        wraps = True
                        row = 0
                        xs = xi - offset
                        if xs < 0.0:
                            xs += Lx
                    col = min(int(xs / cw), ncx - 1) + k - 3
                    wraps |= col < 0 or col >= ncx
                    c = row * ncx + _wrap_col(col, ncx)
                m0 = cstart[c]
                m1 = cstart[c + 1]
            # cells next to each other in a row are next to each other in the slots: one
            # range (the same slots in the same order), so the inner loop exits twice, not 5 times
            if nr > 0 and m0 == hi[nr - 1]:
                hi[nr - 1] = m1
            else:
                lo[nr] = m0
                hi[nr] = m1
                nr += 1
        for q in range(nr):
            for m in range(lo[q], hi[q]):
                if skip is not None:
                    if sskip[m]:
                        continue
                if wraps:
                    dx, dy = displacement(xi, yi, sx[m], sy[m], Lx, Ly, offset)
                else:  # all partners in neighbouring cells, none across a boundary: the direct vector
                    dx = xi - sx[m]
                    dy = yi - sy[m]
                s = ri + sr[m]
                rc = s + skin
                # branch-free: about a quarter of the candidates pass, which no predictor
                # guesses; every candidate is written at the next free index, and only those
                # that pass move the index on (the same pairs in the same order as with a branch)
                j = order[m]
                w = min(count, last)
                pi[w] = i
                pj[w] = j
                pc[w] = s
                count += (dx * dx + dy * dy < rc * rc) & (j != e0) & (j != e1)
    return count


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def _share_offsets(lens, stride, start, at):
    """Where each unit's pairs go when the threaded searches' shares (``lens`` pairs in shares
    of ``stride`` slots) are copied one after the other from ``start``: ``at[u]`` for unit u,
    ``at[units]`` the end.  False when a unit filled its share (its last slot may hold a
    candidate written over a pair): the caller then searches on one thread."""
    at[0] = start
    for u in range(lens.shape[0]):
        if lens[u] >= stride:
            return False
        at[u + 1] = at[u] + lens[u]
    return True


def _copy_shares_source(lens, base, stride, at, spi, spj, spc, pi, pj, pc):
    """Copy unit u's ``lens[u]`` pairs from slot ``base + u * stride`` of ``spi``/``spj``/``spc``
    to slot ``at[u]`` of ``pi``/``pj``/``pc`` (other arrays), the units at once."""
    nu = lens.shape[0]
    flags = np.empty(nu, dtype=np.int64)
    clear(flags, nu)
    team = members(nu)
    for who in prange(team):  # each unit done by the member that claims it (engine.threads)
        for s in range(nu):
            u = unit(who, s, nu, team)
            if claim(flags, u):
                b = base + u * stride
                o = at[u]
                for k in range(lens[u]):
                    pi[o + k] = spi[b + k]
                    pj[o + k] = spj[b + k]
                    pc[o + k] = spc[b + k]


#: the copy on numba's threads; only the threaded searches call it
_copy_shares = threaded(_copy_shares_source, "copy_shares", wrapper=False, **TWINS)


def build_parallel(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, start):
    """:func:`build` with its strips searched at once (the source of :data:`build_threaded`):
    each strip writes its pairs into its own share of ``nl.spare`` (capacity / strips), then
    the shares are copied into ``pi``/``pj``/``pc`` one after the other, so the list, its
    offsets and the count are :func:`build`'s bits.  A strip that outgrows its share (or a list
    with one strip) falls back to :func:`build` (the same result, on one thread)."""
    seg = nl.blocks.bulk
    nstrips = nl.blocks.first.shape[0] - 1
    spi, spj, spc = nl.spare
    pi, pj, pc = nl.pi, nl.pj, nl.pc
    stride = spi.shape[0] // max(nstrips, 1)
    if nstrips < 2 or stride < 2 or spi.shape[0] != pi.shape[0]:  # the shares must fit in pi as well
        return build(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, start)
    _skip_slots(nl, skip, pos.shape[0])
    lens = np.empty(nstrips, dtype=np.int64)
    lohi = np.empty((nstrips, 10), dtype=np.int64)
    flags = np.empty(nstrips, dtype=np.int64)
    clear(flags, nstrips)
    team = members(nstrips)
    for who in prange(team):  # each strip searched by the member that claims it (engine.threads)
        for s in range(nstrips):
            st = unit(who, s, nstrips, team)
            if claim(flags, st):
                b = st * stride
                lens[st] = _strip_pairs(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, st, b,
                                        b + stride - 1, spi, spj, spc, lohi[st]) - b
    if not _share_offsets(lens, stride, start, seg):
        return build(nl, pos, rad, Lx, Ly, offset, skip, excl_prev, excl_next, start)
    seg[nstrips + 1] = seg[nstrips]  # the bulk search leaves no pair to the serial rest
    _no_gaps(nl.blocks)
    _copy_shares(lens, 0, stride, seg, spi, spj, spc, pi, pj, pc)
    return seg[nstrips] - start


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def build_cross(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, start):
    """Every pair with at least one particle in ``nl.zone`` (full 3 x 3 stencil around each zone
    particle, the sliding plane included), each pair once, written from ``start`` of ``nl.spare``;
    returns the number of pairs written or, past the arrays' capacity, counted.  By zone
    particle in increasing index (:func:`_cross_pairs`); on threads,
    :func:`build_cross_parallel` gives the same bits."""
    spi, spj, spc = nl.spare
    return _cross_pairs(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, 0, pos.shape[0], start,
                        spi.shape[0] - 1, spi, spj, spc) - start


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def _cross_pairs(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, first, end, count, last, pi, pj, pc):
    """The plane part's search (:func:`build_cross`) from the zone particles of indices
    ``first`` .. ``end`` - 1, writing their pairs into ``pi``/``pj``/``pc`` from index ``count``,
    every write past ``last`` at ``last``; returns the count after them.  Pairs come by i, then
    by stencil cell, then by j within the cell.  A zone partner of smaller index is passed over
    before its distance is computed (the pair is listed from that partner): most of the
    candidates of the rows at the plane are zone particles, and skipping them made the search
    4-23 % faster on one thread, with the same pairs in the same order."""
    ncx, ncy, cells, zone = nl.ncx, nl.ncy, nl.cells, nl.zone
    cstart, order, sx, sy, sr = cells.start, cells.order, cells.x, cells.y, cells.r
    skin = nl.skin + nl.reach  # the listing distance beyond contact (reach 0: the skin, bit for bit)
    cw = Lx / ncx
    ch = Ly / ncy
    interior = ncx >= 4 and ncy >= 4  # as in build
    for i in range(first, end):
        if not zone[i]:
            continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        e0, e1 = _exclusions(excl_prev, excl_next, i)
        cy = min(int(yi / ch), ncy - 1)
        for dyc in range(-1, 2):
            row = cy + dyc
            xs = xi
            wraps = not interior
            if row >= ncy:
                row -= ncy
                xs = xi - offset
                wraps = True
            elif row < 0:
                row += ncy
                xs = xi + offset
                wraps = True
            c0 = int(math.floor(xs / cw))
            if c0 >= 1 and c0 + 1 < ncx:  # the row's three cells are consecutive slots: one range
                nseg = 1
            else:
                nseg = 3
                wraps = True
            for seg in range(nseg):
                if nseg == 1:
                    m0 = cstart[row * ncx + c0 - 1]
                    m1 = cstart[row * ncx + c0 + 2]
                else:
                    c = row * ncx + _wrap_col(c0 + seg - 1, ncx)
                    m0 = cstart[c]
                    m1 = cstart[c + 1]
                for m in range(m0, m1):
                    j = order[m]
                    if zone[j] and j < i:  # a zone pair is listed from its larger index: not from here
                        continue
                    if wraps:
                        dx, dy = displacement(xi, yi, sx[m], sy[m], Lx, Ly, offset)
                    else:  # neighbouring cells, none across a boundary: the direct vector (as in build)
                        dx = xi - sx[m]
                        dy = yi - sy[m]
                    s = ri + sr[m]
                    rc = s + skin
                    w = min(count, last)  # branch-free, as in build
                    pi[w] = i
                    pj[w] = j
                    pc[w] = s
                    # not itself, a zone pair once (from its larger index), no bonded partner
                    keep = (j != i) & ((not zone[j]) | (j > i)) & (j != e0) & (j != e1)
                    count += keep & (dx * dx + dy * dy < rc * rc)
    return count


#: particles (by index) per unit of the threaded plane-part search (:func:`build_cross_parallel`):
#: a constant of the engine, never the thread count; 1024 gives 4 units at N = 4096 (two per
#: thread on two cores) and 64 at N = 65536, each a few tens of microseconds of work
CROSS_CHUNK = 1024


def build_cross_parallel(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, start):
    """:func:`build_cross` with its particles searched in chunks of ``CROSS_CHUNK`` indices at
    once (the source of :data:`build_cross_threaded`): each chunk writes its pairs into its own
    share of ``pi``/``pj``/``pc`` past ``start`` (free until :func:`arrange` fills them from
    ``nl.spare``), then the shares are copied into ``nl.spare`` from ``start`` one after the
    other, so ``nl.spare`` holds :func:`build_cross`'s pairs in its order.  A chunk that outgrows
    its share (or a list with one chunk) falls back to :func:`build_cross` (the same result,
    on one thread)."""
    spi, spj, spc = nl.spare
    pi, pj, pc = nl.pi, nl.pj, nl.pc
    n = pos.shape[0]
    nch = (n + CROSS_CHUNK - 1) // CROSS_CHUNK
    stride = (pi.shape[0] - start) // max(nch, 1)
    if nch < 2 or stride < 2 or spi.shape[0] != pi.shape[0]:  # the shares must fit in spare as well
        return build_cross(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, start)
    lens = np.empty(nch, dtype=np.int64)
    flags = np.empty(nch, dtype=np.int64)
    clear(flags, nch)
    team = members(nch)
    for who in prange(team):  # each chunk searched by the member that claims it (engine.threads)
        for s in range(nch):
            q = unit(who, s, nch, team)
            if claim(flags, q):
                b = start + q * stride
                lo = q * CROSS_CHUNK
                lens[q] = _cross_pairs(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, lo,
                                       min(lo + CROSS_CHUNK, n), b, b + stride - 1, pi, pj, pc) - b
    at = np.empty(nch + 1, dtype=np.int64)
    if not _share_offsets(lens, stride, start, at):
        return build_cross(nl, pos, rad, Lx, Ly, offset, excl_prev, excl_next, start)
    _copy_shares(lens, start, stride, at, pi, pj, pc, spi, spj, spc)
    return at[nch] - start


#: the rows on each side of the sliding plane whose particles a reference lists (``edge``) for
#: :func:`plane_stale`: the two of each side, enough for the row pairs across the plane up to one
#: whole row apart
EDGE_ROWS = 2


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def set_reference(ref, pos, Ly, ncy, strain):
    """Record positions, rows and strain at a build (the origin of the skin check), and the
    particles of the rows at the sliding plane (``edge``, in increasing index)."""
    ch = Ly / ncy
    edge = ref.edge
    ne = 0
    for i in range(pos.shape[0]):
        ref.pos[i, 0] = pos[i, 0]
        ref.pos[i, 1] = pos[i, 1]
        r = int(pos[i, 1] / ch)
        if r >= ncy:
            r = ncy - 1
        ref.row[i] = r
        if r < EDGE_ROWS or r >= ncy - EDGE_ROWS:  # a branch rarely taken (~4 rows of ncy)
            edge[ne] = i
            ne += 1
    ref.nedge[0] = ne
    ref.strain[0] = strain
    ref.indexed[0] = 0


@njit(cache=True, nogil=True, inline="always")
def _since(px, py, rx, ry, Lx, Ly, offset):
    """A particle's displacement [length] from its reference position (rx, ry) to (px, py), both
    wrapped into the box: across the top or bottom since the build, its image continues the old
    frame; then the nearest x image.  Scalars in and out (no array argument to count)."""
    dx = px - rx
    dy = py - ry
    if dy < -0.5 * Ly:  # crossed the top since the build: its image above continues the old frame
        dy += Ly
        dx += offset
    elif dy > 0.5 * Ly:
        dy -= Ly
        dx -= offset
    hx = 0.5 * Lx
    while dx > hx:
        dx -= Lx
    while dx < -hx:
        dx += Lx
    return dx, dy


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def slack(nl, ref, pos, Lx, Ly, offset, strain, skip, use_skip):
    """How much further (length) any unlisted pair's separation may still change before it could
    reach contact, for the list built at ``ref`` (local-frame skin check) and the particles not
    marked in ``skip`` (every particle when ``use_skip`` is false: the cross part's test).
    Negative: the list may miss a contact now.  Uses the list's scratch arrays
    (:func:`row_stats`, then :func:`least_slack`).  ``skip`` is always an array, never None, so
    that both parts' tests share one compiled specialisation."""
    row_stats(nl, ref, pos, Lx, Ly, offset, skip, use_skip)
    return least_slack(nl, ref, Lx, Ly, strain)


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def row_stats(nl, ref, pos, Lx, Ly, offset, skip, use_skip):
    """The first part of :func:`slack`, into the list's scratch: every particle's displacement
    since ``ref`` (``disp``, the skipped ones unwritten) and per cell row (of ``ref.row``) the
    mean displacement (``row_sum``), the particles (``row_cnt``) and the largest deviation from
    the mean (``row_dev``) [length]; each row's sums in increasing particle index."""
    row_sum, row_cnt, row_dev, disp = nl.scratch
    ref_pos, ref_row = ref.pos, ref.row
    nrows = row_cnt.shape[0]
    row_sum[:, :] = 0.0
    row_cnt[:] = 0.0
    row_dev[:] = 0.0
    n = pos.shape[0]
    for i in range(n):
        if use_skip and skip[i]:
            continue
        dx, dy = _since(pos[i, 0], pos[i, 1], ref_pos[i, 0], ref_pos[i, 1], Lx, Ly, offset)
        disp[i, 0] = dx
        disp[i, 1] = dy
        r = ref_row[i]
        row_sum[r, 0] += dx
        row_sum[r, 1] += dy
        row_cnt[r] += 1.0
    for r in range(nrows):
        if row_cnt[r] > 0:
            row_sum[r, 0] /= row_cnt[r]
            row_sum[r, 1] /= row_cnt[r]
    for i in range(n):
        if use_skip and skip[i]:
            continue
        r = ref_row[i]
        ex = disp[i, 0] - row_sum[r, 0]
        ey = disp[i, 1] - row_sum[r, 1]
        e2 = ex * ex + ey * ey
        if e2 > row_dev[r]:
            row_dev[r] = e2
    for r in range(nrows):
        row_dev[r] = math.sqrt(row_dev[r])


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def least_slack(nl, ref, Lx, Ly, strain):
    """The second part of :func:`slack`: its value [length] from the rows' statistics in the
    scratch (:func:`row_stats`, or the same bits row by row: :func:`bulk_slack_parallel`,
    :func:`restat`) -- each row's own spread, then the row pairs out to the distance no pair
    can close, with the image offset's change since the build."""
    skin, r_max, reach = nl.skin, nl.r_max, nl.reach
    row_sum, row_cnt, row_dev, _ = nl.scratch
    nrows = row_cnt.shape[0]
    h = Ly / nrows
    dmax = 0.0
    amax = 0.0
    least = skin
    for r in range(nrows):
        if row_cnt[r] > 0:
            least = min(least, skin - 2.0 * row_dev[r])
            if least < 0.0:
                return least
        dmax = max(dmax, row_dev[r])
        amax = max(amax, math.sqrt(row_sum[r, 0] ** 2 + row_sum[r, 1] ** 2))
    shift = (strain - ref.strain[0]) * Ly  # change of the image offset since the build
    worst = 2.0 * dmax + 2.0 * amax + abs(shift)
    for a in range(nrows):
        if row_cnt[a] == 0:  # no particle of this row takes part (all skipped, or none there)
            continue
        g = 0
        while g < nrows - 1:
            b = a + g + 1
            sx = 0.0
            if b >= nrows:
                b -= nrows
                sx = shift
            thresh = max(skin, g * h - 2.0 * r_max - reach)
            if thresh > worst:
                least = min(least, thresh - worst)  # no farther pair can have less slack
                break
            if row_cnt[b] == 0:
                g += 1
                continue
            ux = row_sum[b, 0] + sx - row_sum[a, 0]
            ux -= Lx * math.floor(ux / Lx + 0.5)
            uy = row_sum[b, 1] - row_sum[a, 1]
            least = min(least, thresh - (row_dev[a] + row_dev[b] + math.sqrt(ux * ux + uy * uy)))
            if least < 0.0:
                return least
            g += 1
    return least


#: the bulk part's threaded staleness test (:func:`bulk_slack_parallel`) sums this many cell rows
#: per unit: a constant of the engine, never the thread count (34 units at N = 65536, 9 at 4096)
SLACK_ROWS = 4


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def sort_by_row(row, keep, order, row_at):
    """The particles i whose row ``row[i]`` is marked in ``keep`` (nrows,), by row, in increasing
    index within each (a stable counting sort): row r's are order[row_at[r]:row_at[r + 1]]
    (``row_at`` (nrows + 1,)); ``order`` must hold them all."""
    nrows = keep.shape[0]
    for r in range(nrows + 1):
        row_at[r] = 0
    for i in range(row.shape[0]):
        r = row[i]
        if keep[r]:
            row_at[r + 1] += 1
    for r in range(nrows):
        row_at[r + 1] += row_at[r]
    at = row_at[:nrows].copy()  # each row's next free slot
    for i in range(row.shape[0]):
        r = row[i]
        if keep[r]:
            order[at[r]] = i
            at[r] += 1


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def index_rows(ref, nrows):
    """``ref.order``/``ref.row_at`` from ``ref.row``: every particle by row (:func:`sort_by_row`),
    and ``ref.indexed`` set.  On one thread even in a threaded run: it runs once per reference
    (~400 µs at N = 65536, where the reference serves ~14 tests with a chain); a threaded form
    (with the row helper inlined as well) made a first threaded run compile 2-6 s longer."""
    sort_by_row(ref.row, np.ones(nrows, dtype=np.bool_), ref.order, ref.row_at)
    ref.indexed[0] = 1


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def _row_of(r, order, lo, hi, skip, pos, ref_pos, Lx, Ly, offset, fresh, disp, row_sum, row_cnt, row_dev):
    """Row ``r``'s mean displacement, count and largest deviation, over its particles
    order[lo:hi] not marked in ``skip``: :func:`row_stats`' sums in its order (increasing index),
    so its bits.  ``fresh``: each displacement computed and written into ``disp`` on the way
    (one pass, the sums' first), else read from it."""
    sx = 0.0
    sy = 0.0
    sc = 0.0
    for k in range(lo, hi):
        i = order[k]
        if skip[i]:
            continue
        if fresh:
            dx, dy = _since(pos[i, 0], pos[i, 1], ref_pos[i, 0], ref_pos[i, 1], Lx, Ly, offset)
            disp[i, 0] = dx
            disp[i, 1] = dy
        else:
            dx = disp[i, 0]
            dy = disp[i, 1]
        sx += dx
        sy += dy
        sc += 1.0
    if sc > 0:
        sx /= sc
        sy /= sc
    m = 0.0
    for k in range(lo, hi):
        i = order[k]
        if skip[i]:
            continue
        ex = disp[i, 0] - sx
        ey = disp[i, 1] - sy
        e2 = ex * ex + ey * ey
        if e2 > m:
            m = e2
    row_sum[r, 0] = sx
    row_sum[r, 1] = sy
    row_cnt[r] = sc
    row_dev[r] = math.sqrt(m)


def bulk_slack_parallel(nl, pos, Lx, Ly, offset, strain):
    """:func:`slack` of the bulk part (the zone skipped), row by row: each unit of ``SLACK_ROWS``
    cell rows sums its rows over their particles in increasing index (from the reference's row
    index, built here the first time after a build), so every row's sums, and the scratch and
    the result, are :func:`slack`'s bits on any number of threads.  The source of
    :data:`bulk_slack_threaded`; on one thread :func:`bulk_slack` runs :func:`slack` itself,
    which needs no index (a bulk test mostly runs once per build there)."""
    ref = nl.bulk
    row_sum, row_cnt, row_dev, disp = nl.scratch
    nrows = row_cnt.shape[0]
    if ref.indexed[0] == 0:
        index_rows(ref, nrows)
    order, row_at, ref_pos, zone = ref.order, ref.row_at, ref.pos, nl.zone
    nu = (nrows + SLACK_ROWS - 1) // SLACK_ROWS
    flags = np.empty(nu, dtype=np.int64)
    clear(flags, nu)
    team = members(nu)
    for who in prange(team):  # each unit's rows done by the member that claims it (engine.threads)
        for s in range(nu):
            q = unit(who, s, nu, team)
            if claim(flags, q):
                for r in range(q * SLACK_ROWS, min(q * SLACK_ROWS + SLACK_ROWS, nrows)):
                    _row_of(r, order, row_at[r], row_at[r + 1], zone, pos, ref_pos, Lx, Ly, offset, True, disp,
                            row_sum, row_cnt, row_dev)
    return least_slack(nl, ref, Lx, Ly, strain)


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def bulk_slack(nl, pos, Lx, Ly, offset, strain):
    """:func:`slack` of the bulk part, the zone particles skipped (its threaded twin, the same
    bits: :data:`bulk_slack_threaded`)."""
    return slack(nl, nl.bulk, pos, Lx, Ly, offset, strain, nl.zone, SKIP_MARKED)


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def restat(nl, ref, pos, Lx, Ly, offset, strain, moved, nm):
    """:func:`slack` of ``ref`` with the zone skipped (the same arguments), right after a test of
    the same positions (whose scratch this reads) and after the particles ``moved[:nm]`` joined the zone
    (:func:`zone_fast`): only the rows that held them are summed again, from the displacements
    that test wrote, over the same particles in the same order as a new test, so the scratch
    and the result are its bits -- every other row's statistics are unchanged.  The rows'
    particles from the reference's row index when it is built, else sorted here."""
    row_sum, row_cnt, row_dev, disp = nl.scratch
    zone, ref_row = nl.zone, ref.row
    nrows = row_cnt.shape[0]
    hit = np.zeros(nrows, dtype=np.bool_)
    for k in range(nm):
        hit[ref_row[moved[k]]] = True
    if ref.indexed[0] != 0:
        order, row_at = ref.order, ref.row_at
    else:  # the rows hit, sorted from one pass over the particles' rows
        order = np.empty(zone.shape[0], dtype=np.int32)
        row_at = np.empty(nrows + 1, dtype=np.int64)
        sort_by_row(ref_row, hit, order, row_at)
    for r in range(nrows):
        if hit[r]:
            _row_of(r, order, row_at[r], row_at[r + 1], zone, pos, ref.pos, Lx, Ly, offset, False, disp,
                    row_sum, row_cnt, row_dev)
    return least_slack(nl, ref, Lx, Ly, strain)


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def edge_stats(ref, pos, Lx, Ly, offset, ncy, mean, count, dev):
    """What :func:`slack` (every particle, none skipped) computes for the four rows at the sliding
    plane, from those rows' particles alone (``ref.edge``): per row (0, 1, ncy - 2, ncy - 1 as
    0 .. 3) the mean displacement ``mean`` (4, 2), the particles ``count`` (4,) and the largest
    deviation from the mean ``dev`` (4,) [length], the same bits (each row's sums in increasing
    index, as there)."""
    edge, ne = ref.edge, ref.nedge[0]
    ref_pos, ref_row = ref.pos, ref.row
    low = ncy - 2 * EDGE_ROWS  # rows ncy - 2, ncy - 1 -> slots 2, 3
    mean[:, :] = 0.0
    count[:] = 0.0
    dev[:] = 0.0
    for k in range(ne):
        i = edge[k]
        r = ref_row[i]
        q = r if r < EDGE_ROWS else r - low
        dx, dy = _since(pos[i, 0], pos[i, 1], ref_pos[i, 0], ref_pos[i, 1], Lx, Ly, offset)
        mean[q, 0] += dx
        mean[q, 1] += dy
        count[q] += 1.0
    for q in range(2 * EDGE_ROWS):
        if count[q] > 0:
            mean[q, 0] /= count[q]
            mean[q, 1] /= count[q]
    for k in range(ne):
        i = edge[k]
        r = ref_row[i]
        q = r if r < EDGE_ROWS else r - low
        dx, dy = _since(pos[i, 0], pos[i, 1], ref_pos[i, 0], ref_pos[i, 1], Lx, Ly, offset)
        ex = dx - mean[q, 0]
        ey = dy - mean[q, 1]
        e2 = ex * ex + ey * ey
        if e2 > dev[q]:
            dev[q] = e2
    for q in range(2 * EDGE_ROWS):
        dev[q] = math.sqrt(dev[q])


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def plane_stale(nl, ref, pos, Lx, Ly, offset, strain):
    """True only if :func:`slack` of the plane part (``ref``, no particle skipped) is negative,
    found from the four rows at the sliding plane alone (:func:`edge_stats`, ~2 % of the
    particles at N = 65536): the row pairs across the plane at most one whole row apart, each
    with the offset's change since the build, are terms of :func:`slack`'s minimum with the same
    bits, and a negative one is reached there (its bound exceeds ``skin``, so :func:`slack`'s
    search does not stop before it).  False says nothing: run :func:`slack`.  The sliding plane's
    slip is what makes the plane part stale (at N = 65536 every such test of the runs of
    docs/measured/threads.md failed there), so the O(N) test runs only when this cannot tell."""
    ncy = nl.ncy
    if ncy < 2 * EDGE_ROWS:  # the four rows are not distinct
        return False
    mean = np.empty((2 * EDGE_ROWS, 2))
    count = np.empty(2 * EDGE_ROWS)
    dev = np.empty(2 * EDGE_ROWS)
    edge_stats(ref, pos, Lx, Ly, offset, ncy, mean, count, dev)
    shift = (strain - ref.strain[0]) * Ly  # as in slack
    h = Ly / ncy
    top = 2 * EDGE_ROWS - 1  # the slot of row ncy - 1 (EDGE_ROWS = 2: slots 0, 1 rows 0, 1; 2, 3 rows ncy - 2, ncy - 1)
    for t in range(3):  # (row ncy - 1, row 0), (ncy - 2, 0), (ncy - 1, 1): slots (a, b), g whole rows between
        a = top if t != 1 else top - 1
        b = 1 if t == 2 else 0
        g = 0 if t == 0 else 1
        if count[a] == 0 or count[b] == 0:
            continue
        thresh = max(nl.skin, g * h - 2.0 * nl.r_max - nl.reach)
        ux = mean[b, 0] + shift - mean[a, 0]
        ux -= Lx * math.floor(ux / Lx + 0.5)
        uy = mean[b, 1] - mean[a, 1]
        need = dev[a] + dev[b] + math.sqrt(ux * ux + uy * uy)
        # slack's term thresh - need, the same bits; a relative 1e-9 below zero keeps it clear of the
        # rounding of slack's own stopping bound (which is at least need, computed otherwise)
        if thresh < need * (1.0 - 1e-9):
            return True
    return False


#: the often-rebuilt part may take in (:func:`zone_fast`) up to this fraction of all particles
#: besides its sliding-plane rows; beyond, a full rebuild starts it afresh from those rows
ZONE_EXTRA = 0.125


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def zone_fast(nl, pos, Lx, Ly, offset, strain):
    """The bulk part went stale (:func:`slack` < 0, whose scratch holds the displacements and the
    row means): instead of rebuilding everything, move the bulk particles that deviate from
    their row's mean displacement by more than ``nl.fast`` x skin -- in a chain scene, the
    beads and the disks they drag -- into the often-rebuilt part.  Their pairs leave the bulk
    part (:func:`compact_bulk`, which the caller runs on the blocks marked here in
    ``blocks.hit``: a stable compaction, the others keep their order) and the caller rebuilds
    the cross part, which holds every pair of a zone particle, so each pair is listed once.
    Returns False with nothing changed (the caller then rebuilds all)
    when ``nl.fast`` is 0, no particle qualifies, the part would take in more than
    ``ZONE_EXTRA`` of all particles, or the bulk would keep less than ``nl.fast`` x skin of
    slack without them."""
    if nl.fast <= 0.0:
        return False
    zone = nl.zone
    row_sum, disp = nl.scratch.row_sum, nl.scratch.disp
    ref_row = nl.bulk.row
    n = pos.shape[0]
    lim = nl.fast * nl.skin
    lim2 = lim * lim
    lo, hi = nl.plane_rows, nl.ncy - nl.plane_rows
    extra = 0  # zone particles taken in since the last full build (outside its plane rows)
    for i in range(n):
        extra += zone[i] and lo <= ref_row[i] < hi
    moved = np.empty(n, dtype=np.int32)
    nm = 0
    for i in range(n):
        if zone[i]:
            continue
        r = ref_row[i]
        ex = disp[i, 0] - row_sum[r, 0]
        ey = disp[i, 1] - row_sum[r, 1]
        if ex * ex + ey * ey > lim2:
            moved[nm] = i
            nm += 1
    if nm == 0 or extra + nm > ZONE_EXTRA * n:
        return False
    for k in range(nm):
        zone[moved[k]] = True
    # the test again without them (np.int64: numba's first typing pass, which sees nm = 0 only,
    # would compile a second restat for the literal 0)
    left = restat(nl, nl.bulk, pos, Lx, Ly, offset, strain, moved, np.int64(nm))
    if left < lim:
        for k in range(nm):
            zone[moved[k]] = False
        return False
    nl.margin[0] = left
    # the bulk blocks holding their pairs: a bulk pair is in the block of the lower of its two
    # strips (neighbours around the box, _block_of), or in the rest
    hit, label = nl.blocks.hit, nl.blocks.label
    nb = hit.shape[0] - 1
    hit[:] = False
    hit[nb] = True
    for k in range(nm):
        s = label[moved[k]]
        hit[s] = True
        hit[s - 1 if s > 0 else nb - 1] = True
    return True


@njit(cache=True, nogil=True, inline="always")
def _compact_block(zone, pi, pj, pc, lo, hi):
    """Drop the pairs with a zone particle from slots lo .. hi - 1, keeping the others' order (the
    pairs before the first dropped one stay where they are, unwritten); returns the new end."""
    p = lo
    while p < hi and not (zone[pi[p]] or zone[pj[p]]):
        p += 1
    out = p
    for q in range(p, hi):
        i = pi[q]
        j = pj[q]
        if zone[i] or zone[j]:
            continue
        pi[out] = i
        pj[out] = j
        pc[out] = pc[q]
        out += 1
    return out


#: :func:`close_gaps`' ``plane``, as numpy booleans (one specialisation; see SKIP_MARKED)
WITH_PLANE, BULK_ONLY = np.bool_(True), np.bool_(False)


@njit(cache=True, nogil=True, inline="always")
def _move_down(pi, pj, pc, lo, hi, to):
    """Pairs lo .. hi - 1 to slots from ``to`` <= lo, in order (a forward copy: safe where they overlap)."""
    if to != lo:
        for q in range(lo, hi):
            pi[to] = pi[q]
            pj[to] = pj[q]
            pc[to] = pc[q]
            to += 1


@njit(cache=True, nogil=True)
def close_gaps(nl, plane):
    """Move each bulk block down onto the end of the one before, over the gaps
    :func:`compact_bulk` left, the blocks' offsets and the bulk count following; with ``plane``,
    the plane part too, onto the bulk part's new end (its offsets following).  No pair changes
    its order within its block, so the force sums keep their bits; ``pi[:counts[0] +
    counts[1]]`` then holds every pair once (:meth:`NeighborList.close_gaps`)."""
    pi, pj, pc, counts = nl.pi, nl.pj, nl.pc, nl.counts
    blk = nl.blocks
    seg, end, cross = blk.bulk, blk.end, blk.cross
    nseg = end.shape[0]
    out = seg[0]
    for b in range(nseg):
        lo, hi = seg[b], end[b]
        seg[b] = out
        _move_down(pi, pj, pc, lo, hi, out)
        out += hi - lo
        end[b] = out
    gap = seg[nseg] - out
    seg[nseg] = out
    counts[0] = out
    if plane and gap > 0:
        _move_down(pi, pj, pc, cross[0], cross[nseg], cross[0] - gap)
        for b in range(nseg + 1):
            cross[b] -= gap


def compact_bulk_parallel(nl):
    """Drop from the bulk part every pair with a zone particle (after :func:`zone_fast`): in each
    block that may hold such pairs (``blocks.hit``), a stable compaction in place, the block's
    end (``blocks.end``) following, so that the block keeps a gap at its end; the other blocks
    are not read (with a chain across the box at N = 65536, a median event touched 22 of 66
    blocks, a third of the pairs: docs/measured/threads.md, "2026-12-24").  Without ``gaps``
    the gaps are then closed (:func:`close_gaps`), the bulk part one run of pairs again.  The
    blocks at once, each by the member that claims it (the source of :func:`compact_bulk` and
    its threaded twin): each block's pairs keep their order, so the bits are the same."""
    zone, pi, pj, pc = nl.zone, nl.pi, nl.pj, nl.pc
    blk = nl.blocks
    seg, end, hit = blk.bulk, blk.end, blk.hit
    nseg = end.shape[0]
    flags = np.empty(nseg, dtype=np.int64)
    clear(flags, nseg)
    team = members(nseg)
    for who in prange(team):  # each block compacted by the member that claims it (engine.threads)
        for s in range(nseg):
            b = unit(who, s, nseg, team)
            if hit[b] and claim(flags, b):
                end[b] = _compact_block(zone, pi, pj, pc, seg[b], end[b])
    if not nl.gaps:
        close_gaps(nl, BULK_ONLY)


#: the bulk compaction on one thread (its threaded twin: :data:`compact_bulk_threaded`)
compact_bulk = njit(cache=True, nogil=True, no_cpython_wrapper=True)(compact_bulk_parallel)


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def set_zone(nl, pos, Ly):
    """The plane part at a full build: the particles of the ``plane_rows`` cell rows on each side
    of the sliding plane."""
    zone, ncy = nl.zone, nl.ncy
    ch = Ly / ncy
    for i in range(pos.shape[0]):
        r = min(int(pos[i, 1] / ch), ncy - 1)
        zone[i] = r < nl.plane_rows or r >= ncy - nl.plane_rows


def before_search_parallel(nl, pos, rad, Lx, Ly, strain, full, compact):
    """What a rebuild does before its searches, in sections that write disjoint arrays (the
    source of :func:`before_search` and its threaded twin, which runs them at once): the cell
    sort and strip labels (``full``: of every particle, the zone set from the rows and the
    strips grouped; else of the plane part's rows, :func:`fill_zone_cells`); the references
    (``full``: both parts', else the plane part's); then, with ``compact``, :func:`compact_bulk`
    (its blocks at once in the threaded twin: as a third section beside these it was the
    longest, and streamed no faster for the company).
    The references are written before the searches know whether the list fits: a list that
    does not is rebuilt at once, at the same state, after growing (:meth:`NeighborList.refresh`,
    the time loop's callers), which writes them again with the same bits."""
    ncy = nl.ncy
    nsec = 2  # (a loop inside a section, or this inside prange(), keeps numba from threading it)
    flags = np.empty(nsec, dtype=np.int64)
    clear(flags, nsec)
    team = members(nsec)
    for who in prange(team):  # each section done by the member that claims it (engine.threads)
        for s in range(nsec):
            sec = unit(who, s, nsec, team)
            if not claim(flags, sec):
                continue
            if sec == 0:
                if full:
                    fill_cells(nl, pos, rad, Lx, Ly)
                    set_zone(nl, pos, Ly)
                    set_labels(nl, EVERY_PARTICLE)
                    group(nl)
                else:
                    fill_zone_cells(nl, pos, rad, Lx, Ly)
                    set_labels(nl, ONLY_ZONE)
            else:
                if full:
                    set_reference(nl.bulk, pos, Ly, ncy, strain)
                set_reference(nl.cross, pos, Ly, ncy, strain)
    if compact:
        compact_bulk(nl)


#: the sections one after the other, on one thread
before_search = njit(cache=True, nogil=True, no_cpython_wrapper=True)(before_search_parallel)


@njit(cache=True, nogil=True, inline="always")
def _block_of(label, nb, i, j):
    """The block a pair (i, j) is summed in: the lower of its particles' strips when they are
    the same or neighbours around the periodic box (block b then writes strips b and b + 1
    only), else ``nb``, the pairs summed last, alone."""
    a = label[i]
    b = label[j]
    d = b - a
    if d < 0:
        d += nb
    if d <= 1:
        return a
    if d == nb - 1:
        return b
    return nb


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def set_labels(nl, only_zone):
    """Each particle's strip (of the cell :func:`fill_cells` put it in): all particles, or with
    ``only_zone`` those of the plane part (the bulk pairs keep the strips they were sorted by)."""
    blk = nl.blocks
    strip, label, cell, zone, ncx = blk.strip, blk.label, nl.cells.cell, nl.zone, nl.ncx
    for i in range(label.shape[0]):
        if only_zone and not zone[i]:
            continue
        label[i] = strip[cell[i] // ncx]


@njit(cache=True, nogil=True, no_cpython_wrapper=True)  # kernels call it: no wrapper
def group(nl):
    """Group the particles by strip (``label``), in increasing index within each: the order in
    which :func:`build` searches, so that its pairs come block by block (a stable counting sort)."""
    blk = nl.blocks
    label, members, first, tally = blk.label, blk.members, blk.first, blk.tally
    nstrips = first.shape[0] - 1
    tally[:] = 0
    for i in range(label.shape[0]):
        tally[label[i]] += 1
    first[0] = 0
    for st in range(nstrips):
        first[st + 1] = first[st] + tally[st]
        tally[st] = first[st]
    for i in range(label.shape[0]):
        st = label[i]
        members[tally[st]] = i
        tally[st] += 1


#: pairs per unit of the sort into blocks (:func:`arrange_parallel`), and the fewest units worth
#: threads (fewer: the pairs are one unit, on the calling thread): constants of the engine, never
#: the thread count (the units only split integer counts, so any units give the same list).  The
#: plane part holds ~2300 pairs at N = 4096 (one unit: threads there took 18-24 against 14-16 us)
#: and ~7500 at 65536 (eight: 34-42 against 48-52 us on two threads; docs/measured/threads.md)
ARRANGE_CHUNK = 1024
ARRANGE_UNITS = 4


def _sort_units(nl, start, n, seg, nch, size):
    """Move the ``n`` pairs the search wrote from ``start`` of ``nl.spare`` to the same slots of
    ``pi``/``pj``/``pc``, grouped by block (:func:`_block_of`) and in search order within each
    block (a stable counting sort), and write the blocks' offsets into ``seg``, taking the pairs
    in ``nch`` units of ``size`` (the source of the one-thread and the threaded kernel): each
    unit counts its pairs per block, the offsets follow block by block and, within a block, unit
    by unit -- the slots of one stable sort -- and each unit then moves its pairs there.  The
    same list and offsets for any units, on any number of threads.  Each pair's block is found
    once and kept for the second pass (half the time: the label look-ups are random reads)."""
    spi, spj, spc = nl.spare
    pi, pj, pc = nl.pi, nl.pj, nl.pc
    label = nl.blocks.label
    nb = seg.shape[0] - 2
    end = start + n
    at = np.empty((nch, nb + 1), dtype=np.int64)  # (np.zeros would be a parallel loop of its own)
    blk = np.empty(n, dtype=np.int32)  # each pair's block, found once
    for q in prange(nch):
        for b in range(nb + 1):
            at[q, b] = 0
        lo = start + q * size
        for p in range(lo, min(lo + size, end)):
            b = _block_of(label, nb, spi[p], spj[p])
            blk[p - start] = b
            at[q, b] += 1
    # (names apart from the units' loops': numba takes a name used after a parallel loop for one it reduces)
    slot = start
    seg[0] = start
    for k in range(nb + 1):
        for u in range(nch):
            c = at[u, k]
            at[u, k] = slot
            slot += c
        seg[k + 1] = slot
    for q in prange(nch):
        lo = start + q * size
        for p in range(lo, min(lo + size, end)):
            b = blk[p - start]
            w = at[q, b]
            at[q, b] = w + 1
            pi[w] = spi[p]
            pj[w] = spj[p]
            pc[w] = spc[p]


_sort_units_here = njit(cache=True, nogil=True, no_cpython_wrapper=True)(_sort_units)
#: what :func:`arrange_parallel` calls for several units: the one-thread kernel, and in the
#: threaded twin the threaded one
_sort_units_apart = _sort_units_here


def arrange_parallel(nl, start, n, seg):
    """The plane part's sort of its pairs into blocks (:func:`_sort_units`; the source of
    :func:`arrange` and its threaded twin): in units of ``ARRANGE_CHUNK`` pairs, at once in the
    threaded twin, or as one unit on the calling thread below ``ARRANGE_UNITS`` units (where
    waking threads costs more than they save)."""
    nch = (n + ARRANGE_CHUNK - 1) // ARRANGE_CHUNK
    if nch < ARRANGE_UNITS:
        _sort_units_here(nl, start, n, seg, 1, max(n, 1))
    else:
        _sort_units_apart(nl, start, n, seg, nch, ARRANGE_CHUNK)


#: the sort into blocks on one thread (its threaded twin: :data:`arrange_threaded`)
arrange = njit(cache=True, nogil=True, no_cpython_wrapper=True)(arrange_parallel)


@njit(cache=True, nogil=True)
def try_refresh(nl, pos, rad, Lx, Ly, offset, strain, mode):
    """Keep the two-part list valid, if it fits.  Returns (what was rebuilt: CHECK nothing,
    CROSS the sliding-plane part, FULL everything; pairs needed).  If the pairs needed exceed
    the capacity, nothing valid was written: grow and call again with the returned ``what`` as
    ``mode`` (which :meth:`NeighborList.refresh` does, in Python; jitted callers return to it).

    The list is a bulk part (pairs between particles outside the sliding-plane ``zone``: the
    ``plane_rows`` top and bottom cell rows at the last full build) and a cross part (every
    pair with a zone particle), stored one after the other in ``pi``/``pj``.  Particles at the
    sliding plane slip past the images at up to rate * Ly, so the cross part goes stale
    quickly; it is small and rebuilt alone, while the bulk part is rebuilt only when the
    bulk's own motion needs it (its staleness test ignores the zone particles).  When the bulk
    goes stale because a few particles run ahead of their rows (a chain dragging disks), those
    join the zone instead (:func:`zone_fast`) and only the cross part is rebuilt.  A cross
    rebuild sorts into cells only the rows its search reads (:func:`fill_zone_cells`).

    ``margin`` holds each part's remaining slack (length): the caller lowers it every step by
    the most any pair can have moved (from the largest speeds and the offset change), and
    the O(N) test (:func:`slack`) runs only when a margin is used up -- for the plane part, only
    when its four rows at the plane do not already show it stale (:func:`plane_stale`).
    ``mode``: CHECK tests the parts whose margin is negative, CROSS or FULL rebuilds without
    testing."""
    counts, margin, zone = nl.counts, nl.margin, nl.zone
    compact = False  # the bulk part must drop the pairs of particles zone_fast moved
    if counts[0] < 0:
        mode = FULL
    if mode == CHECK:
        if margin[0] < 0.0:
            margin[0] = bulk_slack(nl, pos, Lx, Ly, offset, strain)
            if margin[0] < 0.0:
                compact = zone_fast(nl, pos, Lx, Ly, offset, strain)
                mode = CROSS if compact else FULL
        if mode == CHECK and margin[1] < 0.0:
            if plane_stale(nl, nl.cross, pos, Lx, Ly, offset, strain):
                mode = CROSS  # what slack would say, from the rows at the plane
            else:
                margin[1] = slack(nl, nl.cross, pos, Lx, Ly, offset, strain, zone, SKIP_NONE)
                if margin[1] < 0.0:
                    mode = CROSS
        if mode == CHECK:
            return CHECK, counts[0] + counts[1]
    full = mode == FULL
    before_search(nl, pos, rad, Lx, Ly, strain, full, compact)
    if full:
        nb = build(nl, pos, rad, Lx, Ly, offset, zone, nl.excl_prev, nl.excl_next, FROM_START)
    else:
        nb = counts[0]
    nc = build_cross(nl, pos, rad, Lx, Ly, offset, nl.excl_prev, nl.excl_next, nb)
    if nb + nc > nl.pi.shape[0]:
        if full:
            counts[0] = -1
        return mode, nb + nc
    arrange(nl, nb, nc, nl.blocks.cross)
    if full:
        margin[0] = nl.skin
    margin[1] = nl.skin
    counts[0] = nb
    counts[1] = nc
    return mode, nb + nc


#: the threaded twins (engine.threads): the bulk search strip by strip at once, the plane part's
#: chunk by chunk, and :func:`try_refresh` calling them -- the time loop's and FIRE's threaded
#: twins call that; the same bits as the one-thread kernels on any number of threads
build_threaded = threaded(build_parallel, "build_threaded", wrapper=False, **TWINS)
build_cross_threaded = threaded(build_cross_parallel, "build_cross_threaded", wrapper=False, **TWINS)
_sort_units_threaded = threaded(_sort_units, "sort_units_threaded", wrapper=False)
arrange_threaded = threaded(arrange_parallel, "arrange_threaded", wrapper=False, loops=False,
                            _sort_units_apart=_sort_units_threaded)
compact_bulk_threaded = threaded(compact_bulk_parallel, "compact_bulk_threaded", wrapper=False, **TWINS)
before_search_threaded = threaded(before_search_parallel, "before_search_threaded", wrapper=False,
                                  compact_bulk=compact_bulk_threaded, **TWINS)
bulk_slack_threaded = threaded(bulk_slack_parallel, "bulk_slack_threaded", wrapper=False, **TWINS)
try_refresh_threaded = threaded(try_refresh.py_func, "try_refresh_threaded", loops=False, build=build_threaded,
                                bulk_slack=bulk_slack_threaded,
                                build_cross=build_cross_threaded, before_search=before_search_threaded,
                                arrange=arrange_threaded)


def ahead():
    """The kernels :func:`try_refresh` calls, each with the argument types it calls them with:
    [(name, kernel, numba argument types)].  Every kernel set calls the same ones (the list has
    one type for every scene), so a first run may compile them ahead, spread over processes
    (``kernel.compile(types)`` loads or saves numba's cache like a call does); a later compile of
    any caller then loads them.  ``tests/engine/test_compiled.py`` checks these are the types a
    real run compiles."""
    import numba

    n = 8
    t, typeof = _new_parts(n, 10.0, 10.0, 1.0, 0.3), numba.typeof
    pos, rad, x, k = typeof(np.zeros((n, 2))), typeof(np.ones(n)), typeof(0.0), typeof(FROM_START)
    # the list's type from its fields' (what typeof of an NListRef gives, without building one:
    # that would compile or load _as_ref in the process that only lists these)
    ref = NListType([(name, typeof(v)) for name, v in zip(NList._fields, t)])
    ref_t, excl, mask = typeof(t.bulk), typeof(t.excl_prev), typeof(t.zone)
    flag, seg = typeof(ONLY_ZONE), typeof(t.blocks.cross)
    return [("fill_cells", fill_cells, (ref, pos, rad, x, x)),
            ("fill_zone_cells", fill_zone_cells, (ref, pos, rad, x, x)),
            ("set_labels", set_labels, (ref, flag)),
            ("group", group, (ref,)),
            ("build", build, (ref, pos, rad, x, x, x, mask, excl, excl, k)),
            ("build_cross", build_cross, (ref, pos, rad, x, x, x, excl, excl, k)),
            ("arrange", arrange, (ref, k, k, seg)),
            ("set_reference", set_reference, (ref_t, pos, x, k, x)),
            ("slack", slack, (ref, ref_t, pos, x, x, x, x, mask, flag)),
            ("row_stats", row_stats, (ref, ref_t, pos, x, x, x, mask, flag)),
            ("least_slack", least_slack, (ref, ref_t, x, x, x)),
            ("bulk_slack", bulk_slack, (ref, pos, x, x, x, x)),
            ("restat", restat, (ref, ref_t, pos, x, x, x, x, typeof(np.zeros(1, dtype=np.int32)), k)),
            ("plane_stale", plane_stale, (ref, ref_t, pos, x, x, x, x)),
            ("zone_fast", zone_fast, (ref, pos, x, x, x, x)),
            ("compact_bulk", compact_bulk, (ref,)),
            ("close_gaps", close_gaps, (ref, flag)),
            ("set_zone", set_zone, (ref, pos, x)),
            ("before_search", before_search, (ref, pos, rad, x, x, x, flag, flag)),
            ("as_ref", _as_ref, tuple(typeof(v) for v in t))]
