"""A missing reference fails the suite in CI and skips it in a developer's run (tests/references.py)."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROBE = '''
from tests import references
references.module("chainshear_no_such_reference", "the probe reference", "pip install probe")

def test_never_reached():
    pass
'''


@pytest.mark.parametrize("ci, expect", [("true", "fails"), ("", "skips")])
def test_a_missing_reference_fails_in_ci_and_skips_otherwise(tmp_path, ci, expect):
    probe = tmp_path / "test_probe.py"
    probe.write_text(PROBE)
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "CHAINSHEAR_REQUIRE_REFERENCES")}
    env["CI"] = ci
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", str(probe)],
                          capture_output=True, text=True, cwd=tmp_path, env=env)
    out = proc.stdout + proc.stderr
    assert "the probe reference is not installed" in out and "pip install probe" in out
    if expect == "fails":
        assert proc.returncode != 0 and "CI requires every reference" in out
    else:
        assert proc.returncode in (0, 5) and "1 skipped" in out   # 5: the module skipped whole, no test ran
