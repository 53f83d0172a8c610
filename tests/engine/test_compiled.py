"""What a first run compiles: the warm-up compiles only what the scene records, and the
announcement fires on a compile, never on a cache load."""

import os
import subprocess
import sys

from numba import njit

from chainshear.engine import Chains, Observables, Protocol, Sampling, Scene, compiled, kinds
from chainshear.engine.pulled import PulledChainScene


def test_warm_up_scene_records_the_same_observables_and_no_other():
    scene = Scene(n_particles=256, chains=Chains(length=16), protocol=Protocol(rate=0.05, strain=1.0),
                  observables=Observables(f_perp=Sampling(every=0.1)))
    tiny = kinds.of(scene).warm_up(scene)
    on = {name for name in tiny.observables.catalogue.items if getattr(tiny.observables, name) is not None}
    assert on == {name for name in scene.observables.catalogue.items if getattr(scene.observables, name) is not None}
    assert tiny.features() == scene.features()          # the same force terms, so the same kernels
    assert tiny.observables.f_perp.every == scene.observables.catalogue["f_perp"].warm_up.every


def test_pulled_warm_up_keeps_the_scene_observables():
    scene = PulledChainScene()
    tiny = kinds.of(scene).warm_up(scene)
    for name in scene.observables.catalogue.items:
        assert (getattr(tiny.observables, name) is None) == (getattr(scene.observables, name) is None)


def test_kernel_sets_count_force_term_combinations_not_numbers():
    a = Scene(n_particles=256)
    b = Scene(n_particles=1024, protocol=Protocol(rate=0.01, strain=1.0))
    c = Scene(n_particles=256, chains=Chains(length=16))
    d = Scene(n_particles=256, chains=Chains(length=16, stiffness=2.5))
    assert len(compiled.kernel_sets([a, b])) == 1
    assert len(compiled.kernel_sets([a, b, c, d])) == 2
    assert compiled.compile_seconds(compiled.kernel_sets([a, c])) > 0


def test_on_first_compile_fires_once_on_a_compile_and_not_on_a_loaded_kernel():
    calls = []

    @njit
    def f(x):
        return x + 1

    with compiled.on_first_compile(lambda: calls.append(1)):
        f(1)        # compiles
        f(2)        # already compiled
        f(1.5)      # compiles another specialisation: still one call
    assert calls == [1]
    with compiled.on_first_compile(lambda: calls.append(2)):
        f(3)        # nothing to compile
    assert calls == [1]


def test_cache_is_cold_in_an_empty_cache_directory(tmp_path):
    """NUMBA_CACHE_DIR takes precedence over the source's __pycache__ in numba's cache locators:
    pointed at an empty directory, the engine's cache is cold there and the probe looks there."""
    code = ("from chainshear.engine import compiled; "
            "print(compiled.cache_is_cold(), compiled._probe()._cache._cache_file._index_path)")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    cold, path = out.stdout.split()
    assert cold == "True"
    assert path.startswith(str(tmp_path))


def test_parallel_compile_estimate_counts_the_shared_kernels_in_every_process():
    sets = compiled.kernel_sets([Scene(n_particles=256), Scene(n_particles=256, chains=Chains(length=16))])
    one = compiled.compile_seconds(sets)
    two = compiled.compile_seconds(sets, processes=2)
    first = compiled.SECONDS_FIRST_SET["sheared_packing"]
    shared = compiled.SECONDS_SHARED["sheared_packing"]
    assert one == first + compiled.SECONDS_FURTHER_SET["sheared_packing"]
    # the shared kernels split over the two processes, then one set in each, both at once
    assert two == compiled.SECONDS_PROCESS + shared / 2 + (first - shared) < one
    three = compiled.kernel_sets([Scene(n_particles=256), Scene(n_particles=256, chains=Chains(length=16)),
                                  Scene(n_particles=256, chains=Chains(length=16, bending=1.0))])
    assert compiled.compile_seconds(three, processes=2) == compiled.SECONDS_PROCESS + shared / 2 + 1.5 * (first - shared)


FN = '''
from numba import njit

@njit(cache=True)
def twice(x):
    return 2 * x
'''


def test_a_cache_save_waits_for_the_lock_of_its_index(tmp_path):
    """Processes compiling at once (the pipeline's parallel warm-up) save one function's cache
    index in turn: a save holds an exclusive lock on ``<index>.lock``.  Here the test holds that
    lock; a process compiling a new specialisation must wait for it, then save its entry."""
    import fcntl
    import time

    assert compiled.lock_cache_saves()  # installed (by the engine's import), so True
    (tmp_path / "twicemod.py").write_text(FN)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    code = ("import chainshear.engine, twicemod, sys\n"  # the engine's import installs the lock
            "twicemod.twice({arg})\n"
            "print(len(twicemod.twice.stats.cache_misses), twicemod.twice._cache._cache_file._index_path)\n")
    first = subprocess.run([sys.executable, "-c", code.format(arg="1")], env=env, capture_output=True, text=True,
                           timeout=120)
    assert first.returncode == 0, first.stderr
    index = first.stdout.split()[-1]
    with open(index + ".lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        waiting = subprocess.Popen([sys.executable, "-c", code.format(arg="1.5")], env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
        time.sleep(4.0)
        assert waiting.poll() is None, "the save did not wait for the index's lock"
        fcntl.flock(fh, fcntl.LOCK_UN)
    out, err = waiting.communicate(timeout=120)
    assert waiting.returncode == 0, err
    again = subprocess.run([sys.executable, "-c", code.format(arg="2.5")], env=env, capture_output=True, text=True,
                           timeout=120)
    assert again.stdout.split()[0] == "0"  # the float specialisation was saved, after the wait


AHEAD = '''
from chainshear.engine import Chains, Observables, Protocol, Scene, StressSampling, compiled, kinds, run
names = compiled.compile_ahead()
scene = Scene(n_particles=256, chains=Chains(length=16), protocol=Protocol(rate=0.05, strain=0.2),
              observables=Observables(sigma_xy=StressSampling(every=0.1)))
run(kinds.of(scene).warm_up(scene))
for name, kernel, types in compiled.ahead():
    print(name, len(kernel.signatures), [tuple(s) for s in kernel.signatures] == [tuple(types)])
'''


def test_the_shared_kernels_are_compiled_ahead_for_the_types_a_run_calls_them_with(tmp_path):
    """The parallel warm-up compiles :func:`compiled.ahead`'s kernels first, split over its
    processes, so that every kernel set loads them.  That saves time only if the listed types
    are the ones the time loop and FIRE call them with (a literal argument, say, would be a type
    of its own): compiled ahead in an empty cache, a run of a chain scene adds no other
    specialisation of any of them."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", AHEAD], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    rows = [line.split(None, 1) for line in out.stdout.splitlines()]
    assert len(rows) == len(compiled.ahead()) > 10
    wrong = [name for name, verdict in rows if verdict != "1 True"]
    assert not wrong, f"compiled for other argument types as well as the listed ones: {wrong}"


def test_split_ahead_gives_every_shared_kernel_to_one_process():
    names = [name for name, _, _ in compiled.ahead()]
    for parts in (1, 2, 3, 64):
        groups = compiled.split_ahead(parts)
        assert sorted(sum(groups, [])) == sorted(names)
        assert len(groups) == min(parts, len(names))
    assert compiled.split_ahead(2) == compiled.split_ahead(2)  # deterministic
