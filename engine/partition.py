"""Partition: Verlet neighbour lists built from a cell grid, under Lees-Edwards boundaries.

The list holds each pair whose distance is below r_i + r_j + skin exactly once, in pair arrays
``pi``, ``pj`` whose order depends only on the positions (by i, then by cell), in two parts:
the bulk and the rows at the sliding plane, rebuilt separately (see :func:`refresh`).  Cells are at
least 2 r_max + skin wide, so a particle's partners lie in the 3 x 3 cells around it; for the
rows across the sliding plane the three columns are centred on x -/+ offset instead of x.

When to rebuild ("local-frame skin check").  The usual test, rebuild when twice the largest
displacement exceeds the skin, is hopeless for boundary-driven shear: particles next to the
sliding plane move at +-rate*Ly/2 while their neighbours move with them.  What matters is the
change of each pair's separation.  We split the box into the cell rows; d_i is the displacement
of particle i since the build, a_r the mean displacement of row r and D_r the largest deviation
|d_i - a_r| in row r.  A pair that was not listed needs its separation to change by more than
max(skin, g*h - 2 r_max) to come into contact, where g is the number of whole rows between the
two particles' rows and h the row height; the change is at most D_a + D_b + |a_a - a_b| (plus
the offset change for pairs across the sliding plane).  The list is rebuilt when any row pair
violates that -- a rigorous test that lets band particles travel far between rebuilds.
"""

import math

import numpy as np
from numba import njit

from .space import displacement


def grid_shape(Lx, Ly, r_max, skin):
    """Number of cells (ncx, ncy) for the list cut-off 2 r_max + skin; both must be >= 3."""
    rc = 2.0 * r_max + skin
    return int(math.floor(Lx / rc)), int(math.floor(Ly / rc))


class NeighborList:
    """State of a neighbour list: pair arrays, reference positions and strain at the build.

    A plain container (no jitted code inside); the kernels below take its arrays.  ``npairs``
    is -1 when the list must be rebuilt before use.
    """

    def __init__(self, n, Lx, Ly, r_max, skin, capacity=None, plane_rows=2):
        self.ncx, self.ncy = grid_shape(Lx, Ly, r_max, skin)
        if self.ncx < 3 or self.ncy < 3:
            raise ValueError("box too small for the neighbour-list cut-off")
        self.plane_rows = int(min(plane_rows, self.ncy // 3))
        self.skin = float(skin)
        self.r_max = float(r_max)
        self.head = np.empty(self.ncx * self.ncy, dtype=np.int32)
        self.nxt = np.empty(n, dtype=np.int32)
        cap = capacity or max(64, int(12 * n))
        self.pi = np.empty(cap, dtype=np.int32)
        self.pj = np.empty(cap, dtype=np.int32)
        self.counts = np.array([-1, 0], dtype=np.int64)  # bulk pairs, cross pairs; -1: rebuild
        self.zone = np.zeros(n, dtype=np.bool_)
        self.ref_pos = np.zeros((n, 2))
        self.ref_row = np.zeros(n, dtype=np.int32)
        self.ref_strain = np.zeros(1)
        self.cref_pos = np.zeros((n, 2))
        self.cref_row = np.zeros(n, dtype=np.int32)
        self.cref_strain = np.zeros(1)
        self.margin = np.full(2, -1.0)  # remaining slack of the bulk and cross parts
        self.row_sum = np.zeros((self.ncy, 2))
        self.row_cnt = np.zeros(self.ncy)
        self.row_dev = np.zeros(self.ncy)
        self.disp = np.zeros((n, 2))

    @property
    def npairs(self):
        """Pairs in the list (bulk + cross), or -1 when it must be rebuilt."""
        return -1 if self.counts[0] < 0 else int(self.counts[0] + self.counts[1])

    def grow(self, needed):
        """Larger pair arrays, keeping the pairs (a rebuild at the same state refills them)."""
        cap = int(needed * 1.3) + 64
        pi = np.empty(cap, dtype=np.int32)
        pj = np.empty(cap, dtype=np.int32)
        pi[: self.pi.shape[0]] = self.pi[: cap]
        pj[: self.pj.shape[0]] = self.pj[: cap]
        self.pi, self.pj = pi, pj

    def refresh(self, pos, rad, Lx, Ly, offset, strain, excl_prev, excl_next, mode):
        """Run :func:`refresh` (growing the arrays until the list fits); returns what it rebuilt."""
        while True:
            what, need = refresh(pos, rad, Lx, Ly, offset, strain, self.skin, self.r_max, self.ncx, self.ncy,
                                 self.head, self.nxt, self.zone, excl_prev, excl_next, self.pi, self.pj, self.counts,
                                 self.ref_pos, self.ref_row, self.ref_strain, self.cref_pos, self.cref_row,
                                 self.cref_strain, self.row_sum, self.row_cnt, self.row_dev, self.disp,
                                 self.margin, self.plane_rows, mode)
            if need <= self.pi.shape[0]:
                return what
            self.grow(need)
            mode = what

    _STATE = ("zone", "ref_pos", "ref_row", "ref_strain", "cref_pos", "cref_row", "cref_strain", "counts", "margin")

    def state(self):
        """Arrays needed to continue bit-for-bit from a checkpoint."""
        n = max(self.npairs, 0)
        st = {"nl_pi": self.pi[:n].copy(), "nl_pj": self.pj[:n].copy(), "nl_capacity": np.array(self.pi.shape[0])}
        st.update({f"nl_{k}": getattr(self, k).copy() for k in self._STATE})
        return st

    def restore(self, st):
        cap = int(st["nl_capacity"])
        if cap != self.pi.shape[0]:  # same capacity as the saved run: overflows recur at the same steps
            self.pi = np.empty(cap, dtype=np.int32)
            self.pj = np.empty(cap, dtype=np.int32)
        for k in self._STATE:
            getattr(self, k)[...] = st[f"nl_{k}"]
        n = max(self.npairs, 0)
        self.pi[:n] = st["nl_pi"]
        self.pj[:n] = st["nl_pj"]


@njit(cache=True, nogil=True)
def fill_cells(pos, Lx, Ly, ncx, ncy, head, nxt):
    """Linked cell lists; each cell lists its particles in increasing index order."""
    cw = Lx / ncx
    ch = Ly / ncy
    head[:] = -1
    for i in range(pos.shape[0] - 1, -1, -1):
        cx = min(int(pos[i, 0] / cw), ncx - 1)
        cy = min(int(pos[i, 1] / ch), ncy - 1)
        c = cy * ncx + cx
        nxt[i] = head[c]
        head[c] = i


@njit(cache=True, nogil=True, inline="always")
def _try_pair(pos, rad, i, j, xi, yi, ri, Lx, Ly, offset, skin, excl_prev, excl_next, pi, pj, count):
    if excl_prev is not None:
        if j == excl_prev[i] or j == excl_next[i]:
            return count
    dx, dy = displacement(xi, yi, pos[j, 0], pos[j, 1], Lx, Ly, offset)
    rc = ri + rad[j] + skin
    if dx * dx + dy * dy < rc * rc:
        if count < pi.shape[0]:
            pi[count] = i
            pj[count] = j
        count += 1
    return count


@njit(cache=True, nogil=True)
def build(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, skip, excl_prev, excl_next, pi, pj, start):
    """Write, from index ``start`` of ``pi``/``pj``, every pair closer than r_i + r_j + skin
    between particles not marked in ``skip`` (None: all), each pair once; cells must be filled
    (:func:`fill_cells`).  Returns the number of pairs written or, past the arrays' capacity,
    counted.  ``excl_prev``/``excl_next`` (or None) give bonded partners, which are left out.

    Half stencil: from particle i, the later particles of its own cell, the next cell in its
    row, and the three cells of the row above -- for the top row, the bottom row seen through
    the sliding plane, i.e. the columns around x_i - offset.  Needs ncx, ncy >= 3."""
    n = pos.shape[0]
    cw = Lx / ncx
    ch = Ly / ncy
    count = start
    for i in range(n):
        if skip is not None:
            if skip[i]:
                continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        cx = min(int(xi / cw), ncx - 1)
        cy = min(int(yi / ch), ncy - 1)
        for k in range(5):
            if k == 0:
                j = nxt[i]
            elif k == 1:
                j = head[cy * ncx + (cx + 1) % ncx]
            else:
                row = cy + 1
                xs = xi
                if row >= ncy:
                    row = 0
                    xs = xi - offset
                    if xs < 0.0:
                        xs += Lx
                col = (min(int(xs / cw), ncx - 1) + k - 3 + ncx) % ncx
                j = head[row * ncx + col]
            while j >= 0:
                ok = True
                if skip is not None:
                    ok = not skip[j]
                if ok:
                    count = _try_pair(pos, rad, i, j, xi, yi, ri, Lx, Ly, offset, skin, excl_prev, excl_next,
                                      pi, pj, count)
                j = nxt[j]
    return count - start


@njit(cache=True, nogil=True)
def build_cross(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, zone, excl_prev, excl_next, pi, pj, start):
    """Every pair with at least one particle in ``zone`` (full 3 x 3 stencil around each zone
    particle, the sliding plane included), each pair once, written from ``start``."""
    n = pos.shape[0]
    cw = Lx / ncx
    ch = Ly / ncy
    count = start
    for i in range(n):
        if not zone[i]:
            continue
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = rad[i]
        cy = min(int(yi / ch), ncy - 1)
        for dyc in range(-1, 2):
            row = cy + dyc
            xs = xi
            if row >= ncy:
                row -= ncy
                xs = xi - offset
            elif row < 0:
                row += ncy
                xs = xi + offset
            c0 = int(math.floor(xs / cw))
            for dxc in range(-1, 2):
                j = head[row * ncx + (c0 + dxc) % ncx]
                while j >= 0:
                    if j != i and (not zone[j] or j > i):
                        count = _try_pair(pos, rad, i, j, xi, yi, ri, Lx, Ly, offset, skin, excl_prev, excl_next,
                                          pi, pj, count)
                    j = nxt[j]
    return count - start


@njit(cache=True, nogil=True)
def build_all(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, excl_prev, excl_next, pi, pj):
    """One list of all pairs (cells filled here); returns the count."""
    fill_cells(pos, Lx, Ly, ncx, ncy, head, nxt)
    return build(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, None, excl_prev, excl_next, pi, pj, 0)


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


@njit(cache=True, nogil=True)
def set_reference(pos, Ly, ncy, strain, ref_pos, ref_row, ref_strain):
    """Record positions, rows and strain at a build (the origin of the skin check)."""
    ch = Ly / ncy
    for i in range(pos.shape[0]):
        ref_pos[i, 0] = pos[i, 0]
        ref_pos[i, 1] = pos[i, 1]
        r = int(pos[i, 1] / ch)
        if r >= ncy:
            r = ncy - 1
        ref_row[i] = r
    ref_strain[0] = strain


@njit(cache=True, nogil=True)
def slack(pos, ref_pos, ref_row, ref_strain, strain, Lx, Ly, offset, skin, r_max,
          row_sum, row_cnt, row_dev, disp, skip):
    """How much further (length) any unlisted pair's separation may still change before it could
    reach contact, for the list built at ``ref_*`` (local-frame skin check) and the particles not
    marked in ``skip`` (None: all).  Negative: the list may miss a contact now.  ``row_*`` and
    ``disp`` (N x 2) are scratch arrays."""
    nrows = row_cnt.shape[0]
    h = Ly / nrows
    row_sum[:, :] = 0.0
    row_cnt[:] = 0.0
    row_dev[:] = 0.0
    n = pos.shape[0]
    hy = 0.5 * Ly
    hx = 0.5 * Lx
    for i in range(n):
        if skip is not None:
            if skip[i]:
                continue
        dx = pos[i, 0] - ref_pos[i, 0]
        dy = pos[i, 1] - ref_pos[i, 1]
        if dy < -hy:  # crossed the top since the build: its image above continues the old frame
            dy += Ly
            dx += offset
        elif dy > hy:
            dy -= Ly
            dx -= offset
        while dx > hx:
            dx -= Lx
        while dx < -hx:
            dx += Lx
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
        if skip is not None:
            if skip[i]:
                continue
        r = ref_row[i]
        ex = disp[i, 0] - row_sum[r, 0]
        ey = disp[i, 1] - row_sum[r, 1]
        e2 = ex * ex + ey * ey
        if e2 > row_dev[r]:
            row_dev[r] = e2
    dmax = 0.0
    amax = 0.0
    least = skin
    for r in range(nrows):
        row_dev[r] = math.sqrt(row_dev[r])
        if row_cnt[r] > 0:
            least = min(least, skin - 2.0 * row_dev[r])
            if least < 0.0:
                return least
        dmax = max(dmax, row_dev[r])
        amax = max(amax, math.sqrt(row_sum[r, 0] ** 2 + row_sum[r, 1] ** 2))
    shift = (strain - ref_strain[0]) * Ly  # change of the image offset since the build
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
            thresh = max(skin, g * h - 2.0 * r_max)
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


CHECK, CROSS, FULL = 0, 1, 2


@njit(cache=True, nogil=True)
def refresh(pos, rad, Lx, Ly, offset, strain, skin, r_max, ncx, ncy, head, nxt, zone, excl_prev, excl_next,
            pi, pj, counts, ref_pos, ref_row, ref_strain, cref_pos, cref_row, cref_strain,
            row_sum, row_cnt, row_dev, disp, margin, plane_rows, mode):
    """Keep the two-part list valid.  Returns (what was rebuilt: 0 nothing, 1 cross, 2 full,
    pairs needed).  If the pairs needed exceed the capacity, grow and call again with the
    same ``mode`` as returned.

    The list is a bulk part (pairs between particles outside the sliding-plane ``zone``: the
    ``plane_rows`` top and bottom cell rows at the last full build) and a cross part (every
    pair with a zone particle), stored one after the other in ``pi``/``pj``.  Particles at the
    sliding plane slip past the images at up to rate * Ly, so the cross part goes stale
    quickly; it is small and rebuilt alone, while the bulk part is rebuilt only when the
    bulk's own motion needs it (its staleness test ignores the zone particles).

    ``margin`` holds each part's remaining slack (length): the caller lowers it every step by
    the most any pair can have moved (from the largest speeds and the offset change), and
    the O(N) test (:func:`slack`) runs only when a margin is used up.  ``mode``: CHECK tests
    the parts whose margin is negative, CROSS or FULL rebuilds without testing."""
    if counts[0] < 0:
        mode = FULL
    if mode == CHECK:
        if margin[0] < 0.0:
            margin[0] = slack(pos, ref_pos, ref_row, ref_strain, strain, Lx, Ly, offset, skin, r_max,
                              row_sum, row_cnt, row_dev, disp, zone)
            if margin[0] < 0.0:
                mode = FULL
        if mode == CHECK and margin[1] < 0.0:
            margin[1] = slack(pos, cref_pos, cref_row, cref_strain, strain, Lx, Ly, offset, skin, r_max,
                              row_sum, row_cnt, row_dev, disp, None)
            if margin[1] < 0.0:
                mode = CROSS
        if mode == CHECK:
            return 0, counts[0] + counts[1]
    fill_cells(pos, Lx, Ly, ncx, ncy, head, nxt)
    ch = Ly / ncy
    if mode == FULL:
        for i in range(pos.shape[0]):
            r = min(int(pos[i, 1] / ch), ncy - 1)
            zone[i] = r < plane_rows or r >= ncy - plane_rows
        nb = build(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, zone, excl_prev, excl_next, pi, pj, 0)
    else:
        nb = counts[0]
    nc = build_cross(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, zone, excl_prev, excl_next, pi, pj, nb)
    if nb + nc > pi.shape[0]:
        if mode == FULL:
            counts[0] = -1
        return mode, nb + nc
    if mode == FULL:
        set_reference(pos, Ly, ncy, strain, ref_pos, ref_row, ref_strain)
        margin[0] = skin
    set_reference(pos, Ly, ncy, strain, cref_pos, cref_row, cref_strain)
    margin[1] = skin
    counts[0] = nb
    counts[1] = nc
    return mode, nb + nc
