"""Stable identifiers for tasks and packings.

A task is named by the SHA-256 of the canonical JSON of its fully resolved scene, its packing's
identity and the task-file layout version (``pipeline.study``), a packing by that of
``Scene.packing_dict()``.  Values are normalised first (the signac pitfall: ``1`` and ``1.0``,
or ``0.1 + 0.2`` and ``0.3``, must not name different tasks): floats are rounded to 12
significant digits and written as floats, integral floats of int fields are already ints (the
scene converts them), -0.0 is 0.0, tuples are lists, and keys are sorted.
"""

import hashlib
import json
import math


def normalise(value):
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if value == 0.0:
            return 0.0
        if not math.isfinite(value):
            return repr(value)
        return float(f"{value:.12g}")
    if isinstance(value, dict):
        return {str(k): normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [normalise(v) for v in value]
    if hasattr(value, "item"):  # numpy scalar
        return normalise(value.item())
    raise TypeError(f"cannot hash a {type(value).__name__}")


def canonical_json(data):
    return json.dumps(normalise(data), sort_keys=True, separators=(",", ":"))


def digest(data, length=16):
    """Hex digest (first ``length`` characters) of the canonical JSON of ``data``."""
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:length]
