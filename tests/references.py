"""The references the suite holds chainshear against, and what happens when one is missing.

LAMMPS (the same model in another engine), ASE (an extended-XYZ reader no one here wrote), the
IOOS CF compliance checker and the documentation toolchain (Sphinx, MyST-NB) are the point of
the tests that use them.  In CI (``CI`` set, as ``.ci/run`` runs: the test and docs extras are
installed) a missing or unimportable one fails the suite with what to install, so that a wheel
that stops importing cannot turn ~60 checks into silent skips.  A developer's own run without
the extras skips them, and pytest's summary (``-ra``) says so once per reason.
"""

import importlib
import os

import pytest


def required():
    """Whether references must be present: in CI, or when CHAINSHEAR_REQUIRE_REFERENCES=1."""
    if os.environ.get("CHAINSHEAR_REQUIRE_REFERENCES", "") not in ("", "0"):
        return True
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def missing(what, install, error=""):
    """Fail (CI) or skip (a local run) the calling module or test: ``what`` is missing."""
    why = f"{what} is not installed or does not import{': ' + error if error else ''}; install it with {install}"
    if required():
        pytest.fail(f"{why} (CI requires every reference: the suite would otherwise skip its checks)",
                    pytrace=False)
    pytest.skip(why, allow_module_level=True)


def module(name, what, install):
    """Import and return module ``name``, or :func:`missing`."""
    try:
        return importlib.import_module(name)
    except Exception as err:  # an ImportError, or a wheel whose shared library fails to load
        missing(what, install, f"{type(err).__name__}: {err}")


def lammps():
    """The engine's LAMMPS bridge when LAMMPS runs here, else :func:`missing`."""
    from chainshear.engine import lammps

    try:
        lammps._lammps_module()
    except Exception as err:
        missing("LAMMPS (the lammps and mpich wheels)", 'pip install ".[lammps]"', f"{type(err).__name__}: {err}")
    return lammps
