"""The tasks' side of a run: the warm-up compiles what the tasks need before they fan out."""

import os
import subprocess
import sys

CODE = """
from chainshear.engine import PulledChainScene
from chainshear.pipeline.tasks import warm_up

scenes = [PulledChainScene(length=5, duration=2.0, observables={"force": {"every": 1.0}}).to_dict(),
          PulledChainScene(length=5, duration=2.0, observables={"force": {"every": 1.0},
                                                               "configuration": {"every": 1.0}}).to_dict()]
said = []
warm_up(scenes, log=said.append, parallel=PARALLEL)
print("SAID", len(said))
"""


def test_kernel_sets_compiled_in_parallel_processes_are_all_in_the_cache(tmp_path):
    """The parallel warm-up (a first run after an install) compiles each kernel set in a process
    of its own at once; everything they compiled is then in numba's cache: the same warm-up,
    serial, in a new process compiles nothing (it would say so)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    first = subprocess.run([sys.executable, "-c", CODE.replace("PARALLEL", "True")], env=env, capture_output=True,
                           text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    assert "SAID 1" in first.stdout  # announced once, before the processes compile
    again = subprocess.run([sys.executable, "-c", CODE.replace("PARALLEL", "False")], env=env, capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert "SAID 0" in again.stdout, "the serial warm-up compiled something the parallel one had not cached"


def test_a_warm_up_whose_processes_cannot_build_the_scene_compiles_in_the_driver():
    """A force term registered only in this process (the sticky fixture) is unknown to the
    warm-up's fresh processes: they fail, and the driver compiles the set itself."""
    from chainshear.engine import Chains, Protocol, Scene
    from chainshear.pipeline.tasks import warm_up
    from tests.engine import sticky

    with sticky.registered():
        own = Scene(n_particles=64, chains=Chains(length=4, stickiness=0.05), protocol=Protocol(rate=0.5, strain=0.02))
        plain = Scene(n_particles=64, protocol=Protocol(rate=0.5, strain=0.02))
        warm_up([own.to_dict(), plain.to_dict()], parallel=True)
