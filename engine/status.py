"""Status codes of the jitted loops, as named constants.

Kernels return plain integers (numba folds these module constants at compile time); Python
turns them into :class:`Status` members to name them.
"""

from enum import IntEnum


class Status(IntEnum):
    OK = 0            #: the requested steps were done
    NONFINITE = 1     #: a position or velocity became NaN or infinite
    OVERLAP = 2       #: two disks came closer than (1 - numerics.max_overlap) x their contact distance
    SPEED = 3         #: a speed exceeded numerics.max_speed x max(rate * Ly, 1)
    LIST_FULL = 4     #: the neighbour list's arrays are too small: grow them and call again
    NOT_CONVERGED = 5  #: FIRE reached relax.max_steps before its force tolerance


OK, NONFINITE, OVERLAP, SPEED, LIST_FULL, NOT_CONVERGED = (int(s) for s in Status)

TEXT = {
    Status.NONFINITE: "non-finite positions or velocities",
    Status.OVERLAP: "two disks closer than (1 - numerics.max_overlap) x their contact distance",
    Status.SPEED: "a speed beyond numerics.max_speed x max(rate*Ly, 1)",
}
