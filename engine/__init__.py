"""chainshear engine: sheared packings of soft disks and flexible chains (numba).

The engine knows nothing of files, dask or studies: a scene in, arrays out.

    from chainshear.engine import Scene, Chains, Protocol, run
    scene = Scene(n_particles=1024, chains=Chains(count=1, length=32))
    result = run(scene)
    result.strain, result.sigma_xy

Pieces, by plain names:
    space       the Lees-Edwards box (minimum image, wrapping, the strain protocol)
    partition   neighbour lists (one named structure, ``NList``, handed to kernels as one
                pointer, ``NListRef``; refreshed one way everywhere)
    terms/      force terms, one module each, registered (contacts, bonds, ...)
    topology    the bonded structure the terms share (bonds, angles, exclusions)
    integrate   the leap-frog loop over the scene's terms
    catalogue   observables as registered declarations; ``observe`` declares the sheared
                packing's, ``pulled`` the pulled chain's
    kinds       scene kinds, registered: ``sheared`` (the paper's packings), ``pulled``
    simulate    the one driver: sample plan, event loop, checkpoints, for every kind
    packing     preparation of packings (placement, FIRE); ``stability`` the time-step bound;
    interop     LAMMPS and extended-XYZ files; ``bench`` speed figures
"""

if __name__ != "chainshear.engine":  # the source tree imported as top-level "engine" (python started in the repository)
    raise ImportError(f"the chainshear source folder 'engine/' was imported as '{__name__}'; install the package "
                      "(pip install -e .) and import chainshear.engine (a top-level 'engine' would compile and cache "
                      "its own copy of every kernel under the wrong name)")


from . import compiled

compiled.tolerate_foreign_entries()  # before any cached kernel loads: see its docstring
compiled.lock_cache_saves()  # processes may compile at once (the pipeline's parallel warm-up)

from . import pulled, sheared  # noqa: E402, F401  (each scene kind registers itself)
from .errors import InstabilityError, PlacementError, SceneError
from .kinds import scene_from_dict
from .packing import Packing, prepare
from .pulled import PulledChainScene, PulledObservables
from .sampling import ProfileSampling, Sampling, StressSampling
from .scene import Chains, Numerics, Observables, Protocol, Relax, Scene
from .sheared import ShearedPacking
from .simulate import Result, prefix_samples, run
from .stability import dt_bound
from .status import Status

__version__ = "0.2.0"

__all__ = [
    "Chains", "InstabilityError", "Numerics", "Observables", "Packing", "PlacementError", "ProfileSampling",
    "Protocol", "PulledChainScene", "PulledObservables", "Relax", "Result", "Sampling", "Scene", "SceneError",
    "ShearedPacking", "Status", "StressSampling", "dt_bound", "prefix_samples", "prepare", "run", "scene_from_dict",
]
