"""The bitwise regression guard: small scenes whose every recorded array is stored.

``tests/test_regression.py`` reruns these scenes and compares every array bit for bit with
``tests/data/regression.npz``, and the task hashes of ``studies/demo.toml`` with
``tests/data/regression_hashes.json``.  A restructuring of the engine or the pipeline must pass it
unchanged.  A change that is *meant* to change numbers (a new integrator, a physics fix) must
regenerate the reference knowingly, in its own commit, after the statistical checks pass:

    python -m tests.regression        # rewrites tests/data/regression.npz and the hashes

The scenes are kept small (N <= 256, a few hundred steps) so that the guard takes seconds and the
reference stays a few hundred kB.  They cover every scene kind, protocol, drive and observable.
"""

import json
import os

import numpy as np

from chainshear.engine import prepare, run, scene_from_dict
from chainshear.pipeline import load_study

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DATA = os.path.join(HERE, "data")
ARRAYS = os.path.join(DATA, "regression.npz")
HASHES = os.path.join(DATA, "regression_hashes.json")

_ALL_OBS = {
    "sigma_xy": {"every": 0.02},
    "pressure": {"every": 0.02},
    "energy": {"every": 0.05},
    "velocity_profile": {"every": 0.1, "bins": 8},
    "f_perp": {"every": 0.02},
    "chain_com": {"every": 0.05},
    "snapshot": {"at": [0.0, 0.2]},
}
_STEADY = {"kind": "steady", "rate": 0.2, "strain": 0.3}

#: name -> scene dict (the engine's own dict form, as study files give it)
SCENES = {
    "chain_free": {"n_particles": 128, "protocol": _STEADY, "observables": _ALL_OBS, "seed": 3},
    "one_chain": {"n_particles": 256, "chains": {"count": 1, "length": 12}, "protocol": _STEADY,
                  "observables": _ALL_OBS, "seed": 1},
    "two_chains": {"n_particles": 256, "chains": {"count": 2, "length": 8, "stiffness": 5.0},
                   "protocol": _STEADY, "observables": _ALL_OBS, "seed": 2},
    "cyclic": {"n_particles": 128, "chains": {"count": 1, "length": 8},
               "protocol": {"kind": "cyclic", "rate": 0.2, "amplitude": 0.1, "cycles": 1},
               "observables": dict(_ALL_OBS, sigma_xy={"every": 0.02, "kinetic": True}), "seed": 0},
    "affine_bonded": {"n_particles": 128, "drive": "affine",
                      "chains": {"count": 1, "length": 10, "bonded_contacts": True, "orientation": 60.0},
                      "protocol": _STEADY, "observables": _ALL_OBS, "seed": 4},
    # every force term at once (bending and breakable bonds besides contacts and bonds) and the
    # observable that needs breaking; bonds break within the run (2 % threshold)
    "bending_breaking": {"n_particles": 256, "chains": {"count": 1, "length": 14, "bending": 0.2, "break_strain": 0.02},
                         "protocol": _STEADY, "observables": dict(_ALL_OBS, broken_bonds={"every": 0.02}), "seed": 6},
    "pulled_chain": {"kind": "pulled_chain", "length": 10, "duration": 60.0,
                     "observables": {"force": {"every": 1.0}, "f_perp": {"every": 2.0},
                                     "configuration": {"every": 20.0}}},
}


def compute():
    """{key: array} of every recorded array of every scene, and the demo study's task hashes."""
    out = {}
    for name, d in SCENES.items():
        scene = scene_from_dict(d)
        packing = None
        if scene.kind != "pulled_chain":
            packing = prepare(scene)
            out[f"{name}/packing_pos"] = packing.pos
            out[f"{name}/packing_rad"] = packing.rad
            out[f"{name}/fire_steps"] = np.array(packing.fire_steps)
        res = run(scene, packing=packing)
        for obs, grid in res.samples.items():
            for k, v in grid.items():
                out[f"{name}/{obs}/{k}"] = np.asarray(v)
        for var, v in res.data.items():
            out[f"{name}/{var}"] = np.asarray(v)
        out[f"{name}/n_builds"] = np.array(res.n_builds)
    study = load_study(os.path.join(ROOT, "studies", "demo.toml"))
    hashes = {"tasks": [t.hash for t in study.tasks],
                "packings": [t.packing_hash for t in study.tasks]}
    return out, hashes


def main():
    arrays, hashes = compute()
    os.makedirs(DATA, exist_ok=True)
    np.savez_compressed(ARRAYS, **arrays)
    with open(HASHES, "w") as f:
        json.dump(hashes, f, indent=1)
    print(f"wrote {len(arrays)} arrays to {ARRAYS} ({os.path.getsize(ARRAYS) / 1e3:.0f} kB) and {HASHES}")


if __name__ == "__main__":
    main()
