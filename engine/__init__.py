"""chainshear engine: sheared packings of soft disks and flexible chains (numba).

The engine knows nothing of files, dask or studies: a scene in, arrays out.

    from engine import Scene, Chains, Protocol, run
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=32))
    result = run(scene)
    result.strain, result.sigma_xy

Pieces, by plain names: ``space`` (Lees-Edwards box), ``partition`` (neighbour lists),
``energy`` (force terms), ``integrate`` (leap-frog loop), ``observe`` (observables),
``packing`` (preparation of packings), ``simulate`` (assembly), ``pulled`` (the pulled-chain model),
``stability`` (time-step bound), ``interop`` (LAMMPS and extended-XYZ files).
"""

from .errors import InstabilityError, PlacementError, SceneError
from .packing import Packing, prepare
from .scene import (Chains, Numerics, Observables, ProfileSampling, Protocol, Relax, Sampling, Scene,
                    StressSampling, scene_from_dict)
from .pulled import PulledChainScene, PulledObservables
from .simulate import Result, Simulation, run
from .stability import dt_bound

__version__ = "0.1.0"

__all__ = [
    "Chains", "InstabilityError", "Numerics", "Observables", "Packing", "PlacementError", "ProfileSampling",
    "Protocol", "PulledChainScene", "PulledObservables", "Relax", "Result", "Sampling", "Scene", "SceneError", "Simulation", "StressSampling",
    "dt_bound", "prepare", "run", "scene_from_dict",
]
