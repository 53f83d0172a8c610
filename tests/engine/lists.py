"""Reference neighbour lists for the tests (moved out of engine/partition.py, the hot kernel
module): every pair in one part, and an O(N^2) search with the list's own criterion."""

from numba import njit

from chainshear.engine.partition import build, fill_cells
from chainshear.engine.space import displacement


@njit(cache=True, nogil=True)
def build_all(nl, pos, rad, Lx, Ly, offset):
    """One list of all pairs, in one part (cells filled here); returns the count."""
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
