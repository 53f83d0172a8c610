import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def write_study(tmp_path, text, name="s"):
    p = tmp_path / f"{name}.toml"
    p.write_text(textwrap.dedent(text))
    return str(p)


def cli(*args, timeout=600, **kw):
    """Run the chainshear command in a subprocess, as a user would."""
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "chainshear.pipeline.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


#: an accuracy study (a peak to ``rel`` in ``lo`` .. ``hi`` seeds) on a tiny chain scene: fill in
#: strain, lo, hi, rel with ``str.format``
ACCURACY_STUDY = """
name = "acc"
[scene]
n_particles = 64
[scene.chains]
length = 6
[scene.protocol]
rate = 0.2
strain = {strain}
[scene.observables]
sigma_xy = {{ every = 0.05 }}
f_perp = {{ every = 0.05 }}
velocity_profile = {{ every = 0.25, bins = 4 }}
[sweep]
chain_stiffness = [5.0, 10.0]
[accuracy]
min_seeds = {lo}
max_seeds = {hi}
[[accuracy.target]]
quantity = "peak"
variable = "sigma_xy"
relative_error = {rel}
"""


SMALL = """
name = "small"
[scene]
n_particles = 128
[scene.protocol]
rate = 0.1
strain = 0.5
[scene.observables]
sigma_xy = { every = 0.05 }
[sweep]
chain_length = [0, 10]
rate = [0.1, 0.2]
"""


@pytest.fixture
def small_study(tmp_path):
    return write_study(tmp_path, SMALL, "small")
