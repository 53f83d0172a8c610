"""Scene kinds: each registered with its scene class, its model and its sample dimension.

A scene kind is what a study's ``kind`` names: the sheared packing (:mod:`engine.sheared`) and
the pulled chain (:mod:`engine.pulled`).  Its :class:`SceneKind` record is everything the
driver (:mod:`engine.simulate`) and the pipeline need to know about it:

    scene_class   the frozen scene dataclass (``scene_class.kind`` is the registry key)
    model         ``model(scene, packing=None)``: the object the driver steps (see
                  :mod:`engine.simulate` for what it provides)
    catalogue     its observables (:class:`engine.catalogue.Catalogue`)
    sample_dim    ``sample_dim(scene)``: the dimension its samples are indexed by: "strain",
                  "strain_path" (accumulated |strain|, for cyclic shear) or "pull_time"
    axes          named sweep axes of studies: {name: (dotted scene path, units, long_name)}
    warm_up       ``warm_up(scene)``: a tiny scene with the same force terms and every
                  observable on, to compile its kernels once before fanning out
    prepare       ``prepare(scene)``: the packing the model starts from, or None when the kind
                  has nothing to prepare; ``packing_class`` rebuilds one from its arrays
    checkpoint_every  default sample units between checkpoints of a study's tasks
    cost          ``cost(scene)``: (particle-steps of the run, estimated core-seconds of the run,
                  estimated core-seconds of its preparation) at this engine's measured speed
    extent        ``extent(scene)``: the sample coordinate the run ends at (final accumulated
                  strain; the pulled chain's duration), in the units of ``sample_dim``
    clock         ``clock(scene)``: None when a step is ``per_step`` of the sample coordinate all
                  run long, else a function from a sample value to how far the run has gone
                  in ``per_step`` units when it is reached (a steady run with a ramped rate:
                  :meth:`engine.scene.Protocol.elapsed`); the sample plan rounds that to steps
    trajectory    ``trajectory(scene)``: (key, per_step, features) when a run of the kind is,
                  bit for bit, the first part of any longer run with the same key: ``key`` a
                  dict of every scene field but the run's length and its observables,
                  ``per_step`` one step in sample units, ``features`` what observables may
                  need (see :func:`engine.simulate.prefix_samples`).  None (the default): runs
                  are never cut from longer ones.
    check         ``check(scene)``: the cross-field checks (and resolutions, such as a time step
                  given as a fraction of the stability bound) that need the algorithms --
                  stability, placement, the force terms; the scene's own ``__post_init__``
                  calls it, so that the scene module imports none of them.
    features      ``features(scene)``: names of the force terms the scene declares.
    omega_max     ``omega_max(scene)``: the bound of its highest vibration frequency (1/time).
    preparation   the version of its packings' preparation algorithm (part of their identity).
    deterministic True when a run draws no random number (its seed is unused): one run is
                  the exact value of anything it measures, with no seed-to-seed spread
                  (claims read its single run as exact, :mod:`pipeline.claims`).
"""

from dataclasses import dataclass
from typing import Callable, Optional

from .errors import SceneError


@dataclass(frozen=True)
class SceneKind:
    name: str
    scene_class: type
    model: Callable
    catalogue: object
    sample_dim: Callable
    axes: dict
    warm_up: Callable
    prepare: Optional[Callable] = None
    packing_class: Optional[type] = None
    checkpoint_every: float = 0.5
    cost: Optional[Callable] = None
    extent: Optional[Callable] = None
    clock: Optional[Callable] = None
    trajectory: Optional[Callable] = None
    check: Optional[Callable] = None
    features: Optional[Callable] = None
    omega_max: Optional[Callable] = None
    preparation: int = 0
    deterministic: bool = False


KINDS = {}
#: the kind of a scene or study that does not name one
DEFAULT = "sheared_packing"


def register(kind):
    if kind.name in KINDS:
        raise ValueError(f"scene kind {kind.name!r} is registered already")
    if kind.scene_class.kind != kind.name:
        raise ValueError(f"{kind.scene_class.__name__}.kind is {kind.scene_class.kind!r}, not {kind.name!r}")
    KINDS[kind.name] = kind
    return kind


def get(name):
    """The :class:`SceneKind` called ``name``; a SceneError naming the known kinds otherwise."""
    if name not in KINDS:
        raise SceneError("kind", name, "unknown scene kind", "use " + " or ".join(f'"{k}"' for k in KINDS))
    return KINDS[name]


def of(scene):
    """The :class:`SceneKind` of a scene."""
    return get(scene.kind)


def scene_from_dict(data):
    """Build the right kind of scene from a dict (``kind`` selects it; :data:`DEFAULT` if absent)."""
    return get(data.get("kind", DEFAULT)).scene_class.from_dict(data)
