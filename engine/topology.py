"""Topology: the bonded structure of a packing, as arrays the force terms share.

Chains are runs of consecutive particle indices (``chain_start``, ``chain_len``).  Bond b joins
beads ``bi[b]`` and ``bj[b] = bi[b] + 1`` with rest length ``rest[b] = r_i + r_j`` [length];
``alive[b]`` is 1 until the bond breaks (:mod:`engine.terms.breaking`).  Angles are the triplets
of consecutive beads (``ia``, ``ib``, ``ic``, centre ``ib``) with the indices of their two bonds
(``ab``, ``bc``).  ``excl_prev``/``excl_next`` (N,) give each particle's bonded partners that the
neighbour list leaves out (-1: none), or are None when nothing is excluded (no chain, or
``chains.bonded_contacts``).  The arrays are mutable and shared by reference: a term that breaks
a bond updates ``alive`` and the exclusions in place, and the neighbour list sees it.
"""

from dataclasses import dataclass

import numpy as np


@dataclass
class Topology:
    n: int
    chain_start: np.ndarray
    chain_len: np.ndarray
    bi: np.ndarray
    bj: np.ndarray
    rest: np.ndarray
    alive: np.ndarray
    angles: np.ndarray   # (angles, 5) int32: ia, ib, ic, bond ab, bond bc
    excl_prev: np.ndarray | None
    excl_next: np.ndarray | None

    @property
    def n_bonds(self):
        return int(self.bi.size)

    @classmethod
    def build(cls, rad, chain_start, chain_len, exclude_bonded=True):
        n = rad.shape[0]
        starts = np.asarray(chain_start, dtype=np.int64)
        lens = np.asarray(chain_len, dtype=np.int64)
        if starts.size:
            bi = np.concatenate([np.arange(s, s + L - 1) for s, L in zip(starts, lens)]).astype(np.int32)
        else:
            bi = np.zeros(0, dtype=np.int32)
        bj = (bi + 1).astype(np.int32)
        rest = rad[bi] + rad[bj]
        alive = np.ones(bi.size, dtype=np.uint8)
        ang = []
        b0 = 0
        for s, L in zip(starts, lens):
            for k in range(int(L) - 2):
                ang.append((s + k, s + k + 1, s + k + 2, b0 + k, b0 + k + 1))
            b0 += int(L) - 1
        angles = np.array(ang, dtype=np.int32).reshape(-1, 5)
        excl_prev = excl_next = None
        if bi.size and exclude_bonded:
            excl_prev = np.full(n, -1, dtype=np.int32)
            excl_next = np.full(n, -1, dtype=np.int32)
            excl_next[bi] = bj
            excl_prev[bj] = bi
        return cls(n, starts, lens, bi, bj, rest, alive, angles, excl_prev, excl_next)

    @classmethod
    def of(cls, packing, scene):
        """The topology of a prepared packing under ``scene``'s chain options."""
        return cls.build(packing.rad, packing.chain_start, packing.chain_len,
                         exclude_bonded=not scene.chains.bonded_contacts)
