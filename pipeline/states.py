"""The named states of a study's tasks.

:class:`TaskState` is what a study's dataset says of each task: its ``task_status`` variable
holds these integers, with CF ``flag_values`` and ``flag_meanings`` (:data:`FLAG_VALUES`,
:data:`FLAG_MEANINGS`), as it always has.  :class:`Stored` is what ``chainshear status`` finds
in a store, which also knows a task checkpointed part of the way.
"""

import enum

import numpy as np


class TaskState(enum.IntEnum):
    FAILED = -1      # the task raised; its error is in the store (--retry-failed reruns it)
    MISSING = 0      # planned, not computed (yet)
    DONE = 1         # computed or cut from a longer run: its data are in the dataset
    NOT_NEEDED = 2   # an accuracy study met its targets (and resolved its claims) without it


FLAG_VALUES = np.array([s.value for s in TaskState], dtype=np.int8)
FLAG_MEANINGS = " ".join(s.name.lower() for s in TaskState)


class Stored(str, enum.Enum):
    DONE = "done"
    FAILED = "failed"
    PARTIAL = "partial"    # a checkpoint, no result yet: a run resumes from it
    PENDING = "pending"
