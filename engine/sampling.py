"""Samplings: when an observable is recorded, and the options some observables take.

Cadences are in the scene kind's sample unit: strain for sheared packings (accumulated |strain|
for cyclic runs, so that cadences mean the same at every rate and protocol), time for the pulled
chain.
"""

from dataclasses import dataclass

from .fields import require


@dataclass(frozen=True)
class Sampling:
    """Record ``every`` sample units (0 = not periodically) and/or ``at`` a list of values."""

    every: float = 0.0
    at: tuple[float, ...] = ()

    def __post_init__(self):
        require(self.every >= 0, "every", self.every, "must be >= 0", "give a cadence in strain units, e.g. 0.01")
        require(self.every > 0 or len(self.at) > 0, "every", self.every, "nothing would be recorded",
                "give every > 0 or a list at = [...], or switch the observable off with = false")
        for a in self.at:
            require(a >= 0, "at", self.at, "strains must be >= 0", "list non-negative strains")


@dataclass(frozen=True)
class StressSampling(Sampling):
    """Stress from the virial, sigma_xy = -(1/A) sum x_ij F_ij,y over every force term's
    interactions, positive under positive shear.  ``kinetic`` adds the kinetic term
    -(1/A) sum m v_x v_y (lab frame); default false, as the paper's overdamped dynamics makes it
    negligible and the paper reports the configurational stress."""

    kinetic: bool = False


@dataclass(frozen=True)
class ProfileSampling(Sampling):
    """Velocity profile <v_x>(y) in ``bins`` equal slabs of the box height, instantaneous."""

    bins: int = 64

    def __post_init__(self):
        super().__post_init__()
        require(self.bins >= 2, "bins", self.bins, "must be >= 2", "use e.g. 64")
