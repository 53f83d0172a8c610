"""Preparation of a packing: chains placed first, monomers at random around them, relaxed by FIRE.

Particle order: the beads of chain 0, chain 1, ..., then the monomers.  Everything is
reproducible from the scene's seed (numpy's default_rng).

Chain placement.  Chain c is a straight line of beads 2 * bead_radius apart (the bond rest
length) at ``orientation`` from x, centred at height ``y_center * Ly``; several chains are
evenly spaced across the box (in x for chains steeper than 45 degrees, in y otherwise).  A chain
longer than the box is tall would touch its own periodic image; it is then laid as a helix on
the torus: tilted so that each wrap around y is shifted by ``wrap_spacing`` in x (the slope
keeps the sign of cos(orientation), + for 90 degrees); or, with ``chains.placement = "zigzag"``,
as a zigzag of straight runs spanning the box height once (see ``Chains``).  If beads of the
placed chains still come closer than a bead diameter (other than bonded neighbours) the packing
is refused.
"""

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .errors import PlacementError, SceneError
from .scene import composition  # noqa: F401  (the composition is the scene's; kept importable here)
from .partition import CHECK, FULL, NeighborList, grid_shape, try_refresh, try_refresh_threaded
from .integrate import CHUNK, chunks, pair_forces, pair_forces_threaded
from .space import wrap_range
from .stability import dt_bound, omega_max
from .status import LIST_FULL, NOT_CONVERGED, OK
from .terms import assemble, split
from .terms import declared as declared_terms
from .terms import reach as term_reach
from .threads import TWINS, claim, clear, members, threaded, unit, using
from .terms.base import MONOMER
from .topology import Topology

#: version of the preparation algorithm: part of every packing's identity (``Scene.packing_dict``),
#: so a change to it prepares every sample afresh.  2: FIRE gives the chain beads the inertia that
#: slows their bond vibration to the monomers' frequency and steps at the monomers' stability bound
#: in both stages (1 stepped at the chain's: a chain packing now takes ~45% fewer iterations).
PREPARATION = 3  # 3: FIRE sums forces block by block, particles chunk by chunk (the same bits on any threads)

#: FIRE's settings: inv_mass (N,) [1 / mass], each particle's inverse inertia in FIRE; dt_max
#: [time], its largest step; ftol [force], the convergence tolerance on the largest force;
#: max_steps iterations; max_move [length] per iteration
FireSettings = namedtuple("FireSettings", ["inv_mass", "dt_max", "ftol", "max_steps", "max_move"])


def chain_beads(scene, Lx, Ly):
    """Bead positions (wrapped into the box) of every chain and whether the helix was used."""
    ch = scene.chains
    b = 2.0 * ch.bead_radius
    theta = math.radians(ch.orientation)
    u = np.array([math.cos(theta), math.sin(theta)])
    steep = abs(u[1]) >= abs(u[0])

    def lay(direction):
        out = []
        for c in range(ch.count):
            if steep:
                centre = np.array([(c + 0.5) * Lx / ch.count, ch.y_center * Ly])
            else:
                centre = np.array([0.5 * Lx, (ch.y_center + c / ch.count) * Ly % Ly])
            s = (np.arange(ch.length) - 0.5 * (ch.length - 1)) * b
            pts = centre[None, :] + s[:, None] * direction[None, :]
            pts[:, 0] %= Lx
            pts[:, 1] %= Ly
            out.append(pts)
        return np.concatenate(out)

    pts = lay(u)
    helix = False
    if _closest_nonbonded(pts, ch.count, ch.length, Lx, Ly) < 0.99 * b:
        if ch.placement == "zigzag":
            return _zigzag(ch, Lx, Ly, b), False
        helix = True
        if steep:
            sx = ch.wrap_spacing * (1.0 if u[0] >= -1e-12 else -1.0)
            d = np.array([sx, Ly]) * (1.0 if u[1] > 0 else -1.0)
        else:
            sy = ch.wrap_spacing * (1.0 if u[1] >= -1e-12 else -1.0)
            d = np.array([Lx, sy]) * (1.0 if u[0] > 0 else -1.0)
        pts = lay(d / np.linalg.norm(d))
    return pts, helix


#: smallest cos(alpha) of a zigzag: an apex's second neighbours are 2 b cos(alpha) apart
ZIGZAG_MIN_COS = 0.495


def zigzag_cos(ch, Ly):
    """cos(alpha) of the zigzag that spans the box height once, less 1.05 bead diameters (so the
    chain's two ends do not meet across the periodic boundary)."""
    b = 2.0 * ch.bead_radius
    return (Ly - 1.05 * b) / ((ch.length - 1) * b)


def _zigzag(ch, Lx, Ly, b):
    """Chains laid as zigzags along y, evenly spaced in x, centred at ``y_center * Ly``."""
    ca = min(zigzag_cos(ch, Ly), 1.0)
    sa = math.sqrt(1.0 - ca * ca)
    out = []
    for c in range(ch.count):
        pts = np.zeros((ch.length, 2))
        sign = 1.0
        for i in range(1, ch.length):
            if i > 1 and (i - 1) % ch.zigzag_run == 0:
                sign = -sign
            pts[i] = pts[i - 1] + b * np.array([sign * sa, -ca])
        pts += np.array([(c + 0.5) * Lx / ch.count, ch.y_center * Ly]) - pts.mean(axis=0)
        pts[:, 0] %= Lx
        pts[:, 1] %= Ly
        out.append(pts)
    return np.concatenate(out)


def _closest_nonbonded(pts, count, length, Lx, Ly):
    n = pts.shape[0]
    if n < 2:
        return np.inf
    d = pts[:, None, :] - pts[None, :, :]
    d[..., 0] -= Lx * np.round(d[..., 0] / Lx)
    d[..., 1] -= Ly * np.round(d[..., 1] / Ly)
    r = np.sqrt((d**2).sum(-1))
    idx = np.arange(n)
    same = (idx[:, None] // length) == (idx[None, :] // length)
    near = np.abs(idx[:, None] - idx[None, :]) <= 1
    r[same & near] = np.inf
    return float(r.min())


def check_placement(scene):
    """Refuse, before anything runs, a packing that cannot be built."""
    L = scene.box_length
    r_max = max(max(scene.radii), scene.chains.bead_radius if scene.chains.active else 0.0)
    reach = term_reach(scene)
    ncx, ncy = grid_shape(L, L, r_max, scene.numerics.skin, reach)
    if ncx < 3 or ncy < 3:
        need = 3 * (2 * r_max + scene.numerics.skin + reach)
        raise SceneError("n_particles", scene.n_particles,
                         f"the box ({L:.3g} wide) is too small for the neighbour-list cut-off "
                         f"(needs at least 3 cells of 2 r_max + skin + the force terms' reach = {need / 3:.3g})",
                         f"use more particles (box >= {need:.3g}) or a smaller numerics.skin")
    if not scene.chains.active:
        return
    ch = scene.chains
    if ch.placement == "zigzag" and zigzag_cos(ch, L) < ZIGZAG_MIN_COS:
        raise PlacementError("chains.length", ch.length,
                             f"too long for one zigzag across the box (cos alpha = {zigzag_cos(ch, L):.3f} < "
                             f"{ZIGZAG_MIN_COS}: the runs would fold onto themselves)",
                             'use placement = "helix", a shorter chain or more n_particles')
    pts, helix = chain_beads(scene, L, L)
    if _closest_nonbonded(pts, ch.count, ch.length, L, L) < 0.99 * 2 * ch.bead_radius:
        raise PlacementError("chains.length", ch.length,
                             f"{ch.count} chain(s) of {ch.length} beads at {ch.orientation} degrees do not fit "
                             f"in a {L:.4g} x {L:.4g} box without touching themselves or each other"
                             + (" even as a helix" if helix else " as a zigzag" if ch.placement == "zigzag" else ""),
                             "use shorter or fewer chains, a larger chains.wrap_spacing, or more n_particles")
    if helix:
        wraps = math.ceil((ch.length - 1) * 2 * ch.bead_radius / L)
        if wraps * ch.count * ch.wrap_spacing >= L:
            raise PlacementError("chains.wrap_spacing", ch.wrap_spacing,
                                 f"{wraps} wraps of {ch.count} chain(s) {ch.wrap_spacing} apart exceed the box width {L:.4g}",
                                 "use a smaller wrap_spacing, shorter chains or more n_particles")


@dataclass
class Packing:
    """A prepared, relaxed sample.  Arrays in simulation units; reusable by many runs."""

    pos: np.ndarray          # (N, 2) positions in [0, Lx) x [0, Ly)
    rad: np.ndarray          # (N,) radii
    box: tuple               # (Lx, Ly)
    chain_start: np.ndarray  # (n_chains,) index of each chain's first bead
    chain_len: np.ndarray    # (n_chains,) beads per chain
    fire_steps: int = 0
    max_force: float = 0.0
    helix: bool = False

    @property
    def n(self):
        return self.pos.shape[0]

    def bonds(self):
        """(bi, bj, rest) of all chain bonds, or None for a chain-free packing."""
        if self.chain_start.size == 0:
            return None
        t = Topology.build(self.rad, self.chain_start, self.chain_len)
        return t.bi, t.bj, t.rest

    def to_arrays(self):
        return {
            "pos": self.pos, "rad": self.rad, "box": np.array(self.box),
            "chain_start": self.chain_start, "chain_len": self.chain_len,
            "fire_steps": np.array(self.fire_steps), "max_force": np.array(self.max_force),
            "helix": np.array(int(self.helix)),
        }

    @classmethod
    def from_arrays(cls, a):
        return cls(pos=np.array(a["pos"], dtype=np.float64), rad=np.array(a["rad"], dtype=np.float64),
                   box=tuple(float(v) for v in a["box"]),
                   chain_start=np.array(a["chain_start"], dtype=np.int64),
                   chain_len=np.array(a["chain_len"], dtype=np.int64),
                   fire_steps=int(a["fire_steps"]), max_force=float(a["max_force"]),
                   helix=bool(int(a["helix"])))


@njit(cache=True, nogil=True)
def _fire_sums(force, vel, mobile, lo, hi):
    """Hold the immobile particles of lo .. hi - 1; return (largest |F|^2, F.v, |v|^2, |F|^2)."""
    fmax2 = 0.0
    p = 0.0
    vn = 0.0
    fn = 0.0
    for i in range(lo, hi):
        if not mobile[i]:
            force[i, 0] = 0.0
            force[i, 1] = 0.0
            vel[i, 0] = 0.0
            vel[i, 1] = 0.0
        f2 = force[i, 0] ** 2 + force[i, 1] ** 2
        if f2 > fmax2:
            fmax2 = f2
        p += force[i, 0] * vel[i, 0] + force[i, 1] * vel[i, 1]
        vn += vel[i, 0] ** 2 + vel[i, 1] ** 2
        fn += f2
    return fmax2, p, vn, fn


@njit(cache=True, nogil=True)
def _fire_move(pos, vel, force, inv_mass, lo, hi, keep, mix, dt, max_move, Lx, Ly):
    """FIRE's velocity mixing v = keep v + mix F (keep = 0: from rest), the Euler step
    (each move at most ``max_move``) and the wrap, for particles lo .. hi - 1; zeroes their
    forces for the next sum."""
    for i in range(lo, hi):
        vx = keep * vel[i, 0] + mix * force[i, 0] + dt * force[i, 0] * inv_mass[i]
        vy = keep * vel[i, 1] + mix * force[i, 1] + dt * force[i, 1] * inv_mass[i]
        mx = dt * vx
        my = dt * vy
        m = np.sqrt(mx * mx + my * my)
        if m > max_move:
            mx *= max_move / m
            my *= max_move / m
            vx = mx / dt
            vy = my / dt
        vel[i, 0] = vx
        vel[i, 1] = vy
        pos[i, 0] += mx
        pos[i, 1] += my
        force[i, 0] = 0.0
        force[i, 1] = 0.0
    wrap_range(pos, vel, lo, hi, Lx, Ly, 0.0, 0.0)


def _fire(pos, rad, mobile, Lx, Ly, nl, pair, others, settings):
    """FIRE minimisation of the potential energy of the terms ``pair`` and ``others`` (split by
    :func:`engine.terms.split`; box fixed, no shear).  Particles with ``mobile`` false stay
    put.  Returns (status, steps, largest force): OK converged, NOT_CONVERGED, or LIST_FULL (the
    neighbour list is too small).  The force sums run block by block and the sums over
    particles chunk by chunk, as in :mod:`engine.integrate`: the same bits on any number of
    threads (:func:`fire_threaded`)."""
    n = pos.shape[0]
    inv_mass = settings.inv_mass
    dt_max = settings.dt_max
    max_move = settings.max_move
    vel = np.zeros_like(pos)
    force = np.zeros_like(pos)
    nchunks = chunks(n)
    parts = np.zeros((nchunks, 4))
    flags = np.empty(nchunks, dtype=np.int64)  # the chunks' claims
    alarms = np.zeros(nl.blocks.bulk.shape[0] - 1, dtype=np.int64)
    claims = np.empty(nl.blocks.bulk.shape[0] - 1, dtype=np.int64)  # the force blocks'
    dt = 0.1 * dt_max
    alpha = 0.1
    npos = 0
    what, need = try_refresh(nl, pos, rad, Lx, Ly, 0.0, 0.0, FULL)
    if need > nl.pi.shape[0]:
        return LIST_FULL, 0, np.inf
    fmax = np.inf
    for step in range(settings.max_steps):
        pair_forces(pair, others, pos, rad, Lx, Ly, 0.0, nl, force, alarms, claims)
        clear(flags, nchunks)
        team = members(nchunks)
        for who in prange(team):  # each chunk done by the member that claims it (engine.threads)
            for s in range(nchunks):
                q = unit(who, s, nchunks, team)
                if claim(flags, q):
                    lo = q * CHUNK
                    fmax2, p, vn, fn = _fire_sums(force, vel, mobile, lo, min(lo + CHUNK, n))
                    parts[q, 0] = fmax2
                    parts[q, 1] = p
                    parts[q, 2] = vn
                    parts[q, 3] = fn
        fmax2 = 0.0
        p = 0.0
        vn = 0.0
        fn = 0.0
        for q in range(nchunks):  # in chunk order
            fmax2 = max(fmax2, parts[q, 0])
            p += parts[q, 1]
            vn += parts[q, 2]
            fn += parts[q, 3]
        fmax = np.sqrt(fmax2)
        if fmax < settings.ftol:
            return OK, step, fmax
        keep = 1.0
        mix = 0.0
        if p > 0.0:
            keep = 1.0 - alpha
            mix = alpha * np.sqrt(vn / fn) if fn > 0 else 0.0
            if npos > 5:
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
            npos += 1
        else:
            dt *= 0.5
            alpha = 0.1
            npos = 0
            keep = 0.0  # from rest
        clear(flags, nchunks)
        team = members(nchunks)
        for who in prange(team):
            for s in range(nchunks):
                q = unit(who, s, nchunks, team)
                if claim(flags, q):
                    lo = q * CHUNK
                    _fire_move(pos, vel, force, inv_mass, lo, min(lo + CHUNK, n), keep, mix, dt, max_move, Lx, Ly)
        nl.margin[0] = -1.0  # FIRE's steps are irregular: test every iteration
        nl.margin[1] = -1.0
        what, need = try_refresh(nl, pos, rad, Lx, Ly, 0.0, 0.0, CHECK)
        if need > nl.pi.shape[0]:
            return LIST_FULL, step, fmax
    return NOT_CONVERGED, settings.max_steps, fmax


#: FIRE on one thread, and on numba's threads (the same bits)
fire = njit(cache=True, nogil=True)(_fire)
fire_threaded = threaded(_fire, "fire_threaded", pair_forces=pair_forces_threaded,
                         try_refresh=try_refresh_threaded, **TWINS)


def ahead():
    """FIRE's helpers every kernel set calls, with the argument types FIRE passes (as
    :func:`engine.partition.ahead`): its sums, its move and the move's wrap."""
    import numba

    a2, a1, mask, x, k = (numba.typeof(v) for v in (np.zeros((1, 2)), np.zeros(1), np.zeros(1, dtype=np.bool_), 0.0,
                                                    np.int64(0)))
    return [("fire_sums", _fire_sums, (a2, a2, mask, k, k)),
            ("fire_move", _fire_move, (a2, a2, a2, a1, k, k, x, x, x, x, x, x)),
            ("wrap_range", wrap_range, (a2, a2, k, k, x, x, x, x))]


def neighbor_list(scene, rad, Lx, Ly, topology, relax=False):
    """The neighbour list of ``scene`` for particles of radii ``rad`` in an Lx x Ly box [length]
    with ``topology``'s exclusions: the scene's skin, plane rows and blocks, the reach of the
    terms it declares (``relax``: those FIRE uses; FIRE's list moves no particle to the plane
    part, ``fast_deviation`` 0).  The one place a list is made from a scene.  Its bulk blocks
    may keep gaps (``NeighborList(gaps=True)``: a compaction of only the blocks that held pairs
    of particles joining the plane part) when the pair term summed block by block is the one
    pairwise term the scene declares; a second one reads the whole list, which must then hold
    every pair once at every step."""
    fast = 0.0 if relax else scene.numerics.fast_deviation
    pairwise = sum(1 for t in declared_terms(scene, relax) if t.pairwise)
    return NeighborList(rad.shape[0], Lx, Ly, float(rad.max()), scene.numerics.skin,
                        plane_rows=scene.numerics.plane_rows, fast_deviation=fast, excl_prev=topology.excl_prev,
                        excl_next=topology.excl_next, block_rows=scene.numerics.block_rows,
                        reach=term_reach(scene, relax), gaps=pairwise == 1)


def relax(scene, pos, rad, chain_start, chain_len, mobile, threads=1):
    """Run FIRE on ``pos`` in place (growing the neighbour list as needed) on ``threads``
    threads, with the force terms the scene declares for preparation.  Returns (status, steps,
    largest force)."""
    L = float(scene.box_length)
    topo = Topology.build(rad, chain_start, chain_len, exclude_bonded=not scene.chains.bonded_contacts)
    pair, others = split(*assemble(scene, topo, alarms=False, relax=True))
    nl = neighbor_list(scene, rad, L, L, topo, relax=True)
    kernel = fire if threads == 1 else fire_threaded
    # FIRE's inertia is free (only the minimum matters): the chain beads get the mass that brings
    # their vibration down to the monomers' frequency, so both stages step at the monomers' bound
    # (with the beads held, the first stage has no bead to vibrate anyway)
    nb = int(chain_len.sum())
    bound = 2.0 / omega_max(scene, classes=(MONOMER,), relax=True)
    inv_mass = np.full(pos.shape[0], 1.0 / scene.mass)
    inv_mass[:nb] *= (2.0 / omega_max(scene, relax=True) / bound) ** 2
    settings = FireSettings(inv_mass, scene.relax.dt_max * bound, float(scene.relax.ftol),
                            int(scene.relax.max_steps), 0.1)
    while True:
        with using(threads):
            status, steps, fmax = kernel(pos, rad, mobile, L, L, nl.t, pair, others, settings)
        if status != LIST_FULL:
            return status, steps, fmax
        nl.grow(nl.pi.shape[0] * 2)
        nl.invalidate()


def _spatial_order(pos, rad, nb, L):
    """Renumber the monomers row by row (cells of 4 length units) so that neighbours are near
    in memory; a pure relabelling that speeds up the pair loops at large N."""
    c = 4.0
    ncol = int(L // c) + 1
    key = np.floor(pos[nb:, 1] / c) * ncol + np.floor(pos[nb:, 0] / c)
    order = np.concatenate([np.arange(nb), nb + np.argsort(key, kind="stable")])
    return pos[order].copy(), rad[order].copy()


def prepare(scene, threads=1):
    """Build and relax the packing a scene declares, FIRE on ``threads`` threads.  Deterministic
    in ``scene.seed``: the same bits on any number of threads."""
    rng = np.random.default_rng([scene.seed, 0x5EED])
    L = float(scene.box_length)
    rad = composition(scene)
    ch = scene.chains
    nb = ch.count * ch.length if ch.active else 0
    mono = rad[nb:].copy()
    rng.shuffle(mono)
    rad = np.concatenate([rad[:nb], mono])
    pos = rng.uniform(0.0, L, size=(scene.n_particles, 2))
    helix = False
    if nb:
        beads, helix = chain_beads(scene, L, L)
        pos[:nb] = beads
        chain_start = np.arange(ch.count, dtype=np.int64) * ch.length
        chain_len = np.full(ch.count, ch.length, dtype=np.int64)
    else:
        chain_start = np.zeros(0, dtype=np.int64)
        chain_len = np.zeros(0, dtype=np.int64)
    pos[:, 0] %= L
    pos[:, 1] %= L
    steps = 0
    if nb:
        mobile = np.ones(scene.n_particles, dtype=np.bool_)
        mobile[:nb] = False
        status, s1, fmax = relax(scene, pos, rad, chain_start, chain_len, mobile, threads)
        steps += s1
    mobile = np.ones(scene.n_particles, dtype=np.bool_)
    status, s2, fmax = relax(scene, pos, rad, chain_start, chain_len, mobile, threads)
    steps += s2
    if status == OK:
        pos, rad = _spatial_order(pos, rad, nb, L)
    if status != OK:
        raise PlacementError("relax.max_steps", scene.relax.max_steps,
                             f"FIRE did not reach max force < {scene.relax.ftol} (reached {fmax:.3g})",
                             "raise relax.max_steps or relax.ftol")
    return Packing(pos, rad, (L, L), chain_start, chain_len, fire_steps=steps, max_force=float(fmax),
                   helix=helix)
