"""Reference neighbour lists for the tests (moved out of engine/partition.py, the hot kernel
module): every pair in one part, and an O(N^2) search with the list's own criterion."""

from numba import njit

from chainshear.engine.partition import (SKIP_NONE, arrange, arrange_threaded, build, edge_stats, fill_cells,
                                         index_rows, plane_stale, slack)
from chainshear.engine.space import displacement


@njit(cache=True, nogil=True)
def build_all(nl, pos, rad, Lx, Ly, offset):
    """One list of all pairs, in one part (cells filled here; the particles in the one strip a
    new list has); returns the count."""
    fill_cells(nl, pos, rad, Lx, Ly)
    return build(nl, pos, rad, Lx, Ly, offset, None, nl.excl_prev, nl.excl_next, 0)


@njit(cache=True, nogil=True)
def brute_force_pairs(pos, rad, Lx, Ly, offset, skin, excl_prev, excl_next):
    """Reference O(N^2) search with the same criterion as :func:`build` (for tests)."""
    n = pos.shape[0]
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            if excl_prev is not None:
                if j == excl_prev[i] or j == excl_next[i]:
                    continue
            dx, dy = displacement(pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1], Lx, Ly, offset)
            rc = rad[i] + rad[j] + skin
            if dx * dx + dy * dy < rc * rc:
                out.append((i, j))
    return out


def bulk_pairs(nl):
    """(pi, pj) of the bulk part's pairs, block by block, without the blocks' gaps."""
    import numpy as np

    blk = nl.blocks
    at = np.concatenate([np.arange(lo, hi) for lo, hi in zip(blk.bulk[:-1], blk.end)])
    return nl.pi[at], nl.pj[at]


def plane_pairs(nl):
    """(pi, pj) of the plane part's pairs."""
    n0, n = int(nl.counts[0]), int(nl.counts[0] + nl.counts[1])
    return nl.pi[n0:n], nl.pj[n0:n]


def check_blocks(nl):
    """Assert the invariants that let threads share the force sums (engine.partition, "Blocks"):
    the blocks' segments tile each part of the list in order (a bulk block's pairs ending at or
    before the next block's start), the blocks of one colour write disjoint sets of particles,
    and the work is spread: no block holds more than twice the mean block's pairs.  Returns the
    number of pairs left to the serial rest."""
    import numpy as np

    blk = nl.blocks
    nb = blk.bulk.shape[0] - 2
    n0, n = int(nl.counts[0]), int(nl.counts[0] + nl.counts[1])
    for seg, lo, hi in ((blk.bulk, 0, n0), (blk.cross, n0, n)):
        assert seg[0] == lo and seg[-1] == hi, "the segments do not tile the part"
        assert (np.diff(seg) >= 0).all(), "segments out of order"
    assert ((blk.bulk[:-1] <= blk.end) & (blk.end <= blk.bulk[1:])).all(), "a bulk block ends outside its slots"
    ends = {"bulk": blk.end, "cross": blk.cross[1:]}
    for colour in range(2):
        owner = {}
        for b in range(colour, nb, 2):
            runs = [(blk.bulk[b], ends["bulk"][b]), (blk.cross[b], ends["cross"][b])]
            parts = [nl.pi[lo:hi] for lo, hi in runs] + [nl.pj[lo:hi] for lo, hi in runs]
            for p in np.unique(np.concatenate(parts)).tolist():
                assert owner.setdefault(p, b) == b, f"particle {p} written by blocks {owner[p]} and {b} at once"
    sizes = (blk.end - blk.bulk[:-1])[:nb] + np.diff(blk.cross)[:nb]
    assert sizes.max() <= 2 * sizes.mean(), f"unbalanced blocks: {sizes.tolist()}"
    return int(blk.end[nb] - blk.bulk[nb] + blk.cross[nb + 1] - blk.cross[nb])


@njit(cache=True, nogil=True)
def plane_and_full_tests(nl, ref, pos, Lx, Ly, offset, strain, mean, count, dev):
    """The plane part's two staleness tests against reference ``ref``: (``plane_stale``, the
    slack ``slack`` finds with no particle skipped); ``mean``, ``count``, ``dev`` get
    ``edge_stats``' rows and ``nl.scratch`` slack's (for tests)."""
    stale = plane_stale(nl, ref, pos, Lx, Ly, offset, strain)
    edge_stats(ref, pos, Lx, Ly, offset, nl.ncy, mean, count, dev)
    return stale, slack(nl, ref, pos, Lx, Ly, offset, strain, nl.zone, SKIP_NONE)


@njit(cache=True, nogil=True)
def sort_into_blocks(nl, start, n, threads):
    """The plane part's sort into blocks (``arrange``, or with ``threads`` its threaded twin) of
    the ``n`` pairs from ``start`` of ``nl.spare``, offsets into ``nl.blocks.cross`` (for tests)."""
    if threads:
        arrange_threaded(nl, start, n, nl.blocks.cross)
    else:
        arrange(nl, start, n, nl.blocks.cross)


@njit(cache=True, nogil=True)
def index_by_rows(ref, nrows):
    """The row index of reference ``ref`` (``index_rows``; for tests)."""
    index_rows(ref, nrows)
