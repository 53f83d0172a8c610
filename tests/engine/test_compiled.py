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
