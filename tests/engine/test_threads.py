"""Threads: a run gives the same bits on 1, 2 or 3 threads (engine.threads, "Blocks" in
engine.partition), also when a checkpoint written on one count continues on another."""

import hashlib

import numpy as np
import pytest
from numba import njit, prange

from chainshear.engine import PulledChainScene, prepare, run, scene_from_dict
from chainshear.engine.integrate import block_at, pair_forces, pair_forces_threaded
from chainshear.engine.sheared import ShearedPacking
from chainshear.engine.threads import (TWINS, MAX_MEMBERS, available, claim, clear, finish, finished, members, taken,
                                       threaded, unit, using)

OBS = {"sigma_xy": {"every": 0.02}, "pressure": {"every": 0.02}, "energy": {"every": 0.05},
       "velocity_profile": {"every": 0.1, "bins": 8}, "f_perp": {"every": 0.02}}

SCENES = {
    # N = 4096: several chunks of the leap-frog step (engine.integrate.STEP_CHUNK) and 16 blocks
    "chain": {"n_particles": 4096, "chains": {"count": 1, "length": 64}, "protocol": {"rate": 0.05, "strain": 0.15},
              "observables": OBS, "seed": 2},
    "cyclic": {"n_particles": 1024, "chains": {"count": 1, "length": 32},
               "protocol": {"kind": "cyclic", "rate": 0.2, "amplitude": 0.05, "cycles": 1}, "observables": OBS,
               "seed": 1},
    "breaking": {"n_particles": 1024, "chains": {"count": 1, "length": 32, "bending": 0.2, "break_strain": 0.02},
                 "protocol": {"rate": 0.1, "strain": 0.3}, "observables": dict(OBS, broken_bonds={"every": 0.02}),
                 "seed": 6},
}
SCENES = {name: scene_from_dict(d) for name, d in SCENES.items()}


def _bits(result):
    return {name: np.asarray(v).tobytes() for name, v in result.data.items()}


def test_the_pool_holds_three_threads():
    assert available() >= 3, "tests/conftest.py sets NUMBA_NUM_THREADS=4 before numba is imported"


@pytest.mark.parametrize("name", sorted(SCENES))
def test_one_two_and_three_threads_give_the_same_bits(name):
    scene = SCENES[name]
    pk = prepare(scene)
    results = {k: run(scene, pk, threads=k) for k in (1, 2, 3)}
    ref = _bits(results[1])
    assert ref and all(len(b) > 0 for b in ref.values())
    for k in (2, 3):
        assert _bits(results[k]) == ref, f"{k} threads differ from one"
        assert results[k].n_builds == results[1].n_builds
    if name == "breaking":
        assert results[1].data["broken_bonds"][-1] > 0, "no bond broke: the scene tests nothing"


def test_the_pulled_chain_gives_the_same_bits_on_any_count():
    scene = PulledChainScene(length=10, duration=20.0)
    ref = _bits(run(scene, threads=1))
    assert _bits(run(scene, threads=2)) == ref and _bits(run(scene, threads=3)) == ref


def test_a_checkpoint_written_on_two_threads_continues_on_one_and_three_bit_for_bit():
    scene = SCENES["chain"]
    pk = prepare(scene)
    whole = run(scene, pk, threads=3)
    saved = []
    run(scene, pk, threads=2, on_checkpoint=saved.append, checkpoint_every=0.05)
    assert saved
    for k in (1, 3):
        resumed = run(scene, pk, threads=k, checkpoint=saved[0])
        assert _bits(resumed) == _bits(whole), f"resumed on {k} threads differs"


@pytest.mark.parametrize("threads, words", [(0, ">= 1"), (2.0, "whole number"), ("2", "whole number"),
                                             (True, "whole number"), (10_000, "NUMBA_NUM_THREADS")])
def test_an_impossible_thread_count_is_refused_before_anything_runs(threads, words):
    with pytest.raises(ValueError, match=words) as err:
        run(SCENES["cyclic"], threads=threads)
    assert repr(threads) in str(err.value) or str(threads) in str(err.value)


def test_a_thread_count_that_changes_between_samples_gives_the_same_bits():
    """engine.run(threads=callable): a scheduler may give a running task more cores as other
    tasks finish (pipeline/cores.py); the run is the same bits as on one thread."""
    scene = SCENES["chain"]
    pk = prepare(scene)
    asked = []

    def share():
        asked.append(1 + len(asked) % 3)  # 1, 2, 3, 1, 2, 3, ...
        return asked[-1]

    assert _bits(run(scene, pk, threads=share)) == _bits(run(scene, pk, threads=1))
    assert len(set(asked)) == 3, "the count was not asked between samples"


def _claimed_source(n, done, order):
    """A loop of ``n`` units handed out as claimed (engine.threads): each unit adds 1 to
    ``done[u]`` and, on one thread, its place in the loop to ``order[u]``."""
    flags = np.empty(n, dtype=np.int64)
    clear(flags, n)
    team = members(n)
    for who in prange(team):
        for s in range(n):
            u = unit(who, s, n, team)
            if claim(flags, u):
                done[u] += 1
                order[u] = s


_claimed_one = njit(cache=True)(_claimed_source)
_claimed_threaded = threaded(_claimed_source, "claimed_threaded", **TWINS)


@pytest.mark.parametrize("n", [1, 2, 3, 7, MAX_MEMBERS, MAX_MEMBERS + 1, 200])
def test_a_claimed_loop_does_every_unit_once_on_any_number_of_threads(n):
    """The loops that hand their units out as claimed (the force blocks, the chunks, the list's
    strips and sections) do each unit exactly once on 1, 2 and 3 threads, also with more units
    than members; on one thread in unit order."""
    done, order = np.zeros(n, dtype=np.int64), np.full(n, -1, dtype=np.int64)
    _claimed_one(n, done, order)
    assert (done == 1).all() and (order == np.arange(n)).all()
    for k in (1, 2, 3):
        for _ in range(20):
            done[:] = 0
            with using(k):
                _claimed_threaded(n, done, order)
            assert (done == 1).all(), f"{k} threads: units done {sorted(set(done.tolist()))} times"


@pytest.mark.parametrize("nb", [1, 2, 4, 6, 16, 66, 68, 134])
def test_the_force_blocks_come_in_an_order_where_each_odd_block_follows_its_even_neighbours(nb):
    """``block_at`` lists every block once, and each odd block after the two even blocks beside
    it around the box (they write its particles, and are summed first on any number of threads)."""
    order = [block_at(u, nb) for u in range(nb)]
    assert sorted(order) == list(range(nb))
    place = {b: u for u, b in enumerate(order)}
    for b in range(1, nb, 2):
        assert place[b] > place[b - 1] and place[b] > place[(b + 1) % nb], (b, order)


def _waiting_source(nb, work, seen, runs):
    """The force blocks' loop (engine.integrate._pair_forces) with a stand-in for the sums: an even
    unit spins ``work`` iterations, then writes its stamp; an odd unit records the stamps of the two
    even units beside it, as it finds them."""
    flags = np.empty(nb, dtype=np.int64)
    stamp = np.zeros(nb, dtype=np.int64)
    clear(flags, nb)
    team = members(nb)
    for who in prange(team):
        left = True
        while left:
            left = False
            for s in range(nb):
                b = block_at(unit(who, s, nb, team), nb)
                if taken(flags, b):
                    continue
                if b % 2 == 1 and not (finished(flags, b - 1) and finished(flags, b + 1 if b + 1 < nb else 0)):
                    left = True
                    continue
                if claim(flags, b):
                    runs[b] += 1
                    if b % 2 == 0:
                        x = 0.0
                        for k in range(work[b]):
                            x += np.sqrt(k + 1.0)
                        stamp[b] = 1 + (x < 0)
                    else:
                        seen[b, 0] = stamp[b - 1]
                        seen[b, 1] = stamp[b + 1 if b + 1 < nb else 0]
                    finish(flags, b)


_waiting_one = njit(cache=True)(_waiting_source)
_waiting_threaded = threaded(_waiting_source, "waiting_threaded", **TWINS)


@pytest.mark.parametrize("nb", [2, 4, 16, 68])
def test_an_odd_force_block_waits_for_the_even_blocks_beside_it_on_any_number_of_threads(nb):
    """Without a barrier between the colours, an odd unit runs only after the even units beside it
    have finished, and sees their writes; every unit runs once.  The even units' work varies (the
    first and the last of each thread's share slow), so that a thread would overtake the other."""
    rng = np.random.default_rng(nb)
    for k in (1, 2, 3):
        for _ in range(30):
            work = rng.integers(0, 20000, nb)
            seen, runs = np.zeros((nb, 2), dtype=np.int64), np.zeros(nb, dtype=np.int64)
            with using(k):
                (_waiting_one if k == 1 else _waiting_threaded)(nb, work, seen, runs)
            assert (runs == 1).all(), f"{k} threads: units run {sorted(set(runs.tolist()))} times"
            assert (seen[1::2] == 1).all(), f"{k} threads: an odd unit ran before an even one beside it finished"


def test_the_force_sum_on_threads_gives_the_bits_of_one_thread_every_time():
    """The contact forces of a sheared chain scene (16 blocks, a plane part), summed on 2 and 3
    threads again and again: each time the bits of the one-thread sum (its even block's pairs,
    then its odd block's, for every particle), whichever thread gets which block."""
    m = ShearedPacking(SCENES["chain"], threads=2)
    m.advance(400)
    nl = m.nl
    nb = nl.blocks.bulk.shape[0] - 2
    assert nb >= 4 and nl.counts[1] > 0
    alarms, claims = np.zeros(nb + 1, dtype=np.int64), np.zeros(nb + 1, dtype=np.int64)

    def forces(kernel):
        f = np.zeros_like(m.pos)
        assert kernel(m.pair, m.others, m.pos, m.rad, m.Lx, m.Ly, m.offset(), nl.t, f, alarms, claims) == 0
        return hashlib.sha1(f.tobytes()).hexdigest()

    want = forces(pair_forces)
    for k in (2, 3):
        with using(k):
            got = [forces(pair_forces_threaded) for _ in range(50)]
        wrong = sum(h != want for h in got)
        assert wrong == 0, f"{k} threads: {wrong} of 50 force sums differ from the one-thread bits"
