"""Partition: Verlet neighbour lists built from a cell grid, under Lees-Edwards boundaries.

The list holds each pair whose distance is below r_i + r_j + skin exactly once, in pair arrays
``pi``, ``pj`` whose order depends only on the positions (by i, then by cell).  Cells are at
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

    def __init__(self, n, Lx, Ly, r_max, skin, capacity=None):
        self.ncx, self.ncy = grid_shape(Lx, Ly, r_max, skin)
        if self.ncx < 3 or self.ncy < 3:
            raise ValueError("box too small for the neighbour-list cut-off")
        self.skin = float(skin)
        self.r_max = float(r_max)
        self.head = np.empty(self.ncx * self.ncy, dtype=np.int32)
        self.nxt = np.empty(n, dtype=np.int32)
        cap = capacity or max(64, int(12 * n))
        self.pi = np.empty(cap, dtype=np.int32)
        self.pj = np.empty(cap, dtype=np.int32)
        self.npairs = -1
        self.ref_pos = np.zeros((n, 2))
        self.ref_row = np.zeros(n, dtype=np.int32)
        self.ref_strain = np.zeros(1)
        self.row_sum = np.zeros((self.ncy, 2))
        self.row_cnt = np.zeros(self.ncy)
        self.row_dev = np.zeros(self.ncy)
        self.disp = np.zeros((n, 2))
        self.n_builds = 0

    def grow(self, needed):
        cap = int(needed * 1.3) + 64
        self.pi = np.empty(cap, dtype=np.int32)
        self.pj = np.empty(cap, dtype=np.int32)
        self.npairs = -1

    def state(self):
        """Arrays needed to continue bit-for-bit from a checkpoint."""
        n = max(self.npairs, 0)
        return {
            "nl_pi": self.pi[:n].copy(),
            "nl_pj": self.pj[:n].copy(),
            "nl_npairs": np.array(self.npairs),
            "nl_ref_pos": self.ref_pos.copy(),
            "nl_ref_row": self.ref_row.copy(),
            "nl_ref_strain": self.ref_strain.copy(),
        }

    def restore(self, st):
        n = int(st["nl_npairs"])
        if n > self.pi.shape[0]:
            self.grow(n)
        if n > 0:
            self.pi[:n] = st["nl_pi"]
            self.pj[:n] = st["nl_pj"]
        self.npairs = n
        self.ref_pos[:] = st["nl_ref_pos"]
        self.ref_row[:] = st["nl_ref_row"]
        self.ref_strain[:] = st["nl_ref_strain"]


@njit(cache=True, nogil=True)
def build(pos, rad, Lx, Ly, offset, skin, ncx, ncy, head, nxt, excl_prev, excl_next, pi, pj):
    """Fill ``pi``, ``pj`` with every pair closer than r_i + r_j + skin, each pair once.
    Returns the number of pairs; if it exceeds the capacity of ``pi`` only the count is exact
    (grow and rebuild).  ``excl_prev``/``excl_next`` (or None) give each particle's bonded
    partners, which are left out.

    Half stencil: from particle i, the later particles of its own cell, the next cell in its
    row, and the three cells of the row above -- for the top row, the bottom row seen through
    the sliding plane, i.e. the columns around x_i - offset.  Needs ncx, ncy >= 3."""
    n = pos.shape[0]
    cw = Lx / ncx
    ch = Ly / ncy
    head[:] = -1
    # fill cells in reverse so that each cell lists its particles in increasing index order
    for i in range(n - 1, -1, -1):
        cx = min(int(pos[i, 0] / cw), ncx - 1)
        cy = min(int(pos[i, 1] / ch), ncy - 1)
        c = cy * ncx + cx
        nxt[i] = head[c]
        head[c] = i
    cap = pi.shape[0]
    count = 0
    for i in range(n):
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
                skip = False
                if excl_prev is not None:
                    skip = j == excl_prev[i] or j == excl_next[i]
                if not skip:
                    dx, dy = displacement(xi, yi, pos[j, 0], pos[j, 1], Lx, Ly, offset)
                    rc = ri + rad[j] + skin
                    if dx * dx + dy * dy < rc * rc:
                        if count < cap:
                            pi[count] = i
                            pj[count] = j
                        count += 1
                j = nxt[j]
    return count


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
def is_stale(pos, ref_pos, ref_row, ref_strain, strain, Lx, Ly, offset, skin, r_max,
             row_sum, row_cnt, row_dev, disp):
    """True when the list built at ``ref_*`` may miss a contact now (local-frame skin check).
    ``row_*`` and ``disp`` (N x 2) are scratch arrays."""
    nrows = row_cnt.shape[0]
    h = Ly / nrows
    row_sum[:, :] = 0.0
    row_cnt[:] = 0.0
    row_dev[:] = 0.0
    n = pos.shape[0]
    hy = 0.5 * Ly
    hx = 0.5 * Lx
    for i in range(n):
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
        r = ref_row[i]
        ex = disp[i, 0] - row_sum[r, 0]
        ey = disp[i, 1] - row_sum[r, 1]
        e2 = ex * ex + ey * ey
        if e2 > row_dev[r]:
            row_dev[r] = e2
    dmax = 0.0
    amax = 0.0
    for r in range(nrows):
        row_dev[r] = math.sqrt(row_dev[r])
        if 2.0 * row_dev[r] > skin:
            return True
        dmax = max(dmax, row_dev[r])
        amax = max(amax, math.sqrt(row_sum[r, 0] ** 2 + row_sum[r, 1] ** 2))
    shift = (strain - ref_strain[0]) * Ly  # change of the image offset since the build
    worst = 2.0 * dmax + 2.0 * amax + abs(shift)
    for a in range(nrows):
        g = 0
        while g < nrows - 1:
            b = a + g + 1
            sx = 0.0
            if b >= nrows:
                b -= nrows
                sx = shift
            thresh = max(skin, g * h - 2.0 * r_max)
            if thresh > worst:
                break
            ux = row_sum[b, 0] + sx - row_sum[a, 0]
            ux -= Lx * math.floor(ux / Lx + 0.5)
            uy = row_sum[b, 1] - row_sum[a, 1]
            if row_dev[a] + row_dev[b] + math.sqrt(ux * ux + uy * uy) > thresh:
                return True
            g += 1
    return False
