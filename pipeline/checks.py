"""What the validation of every table of a study file shares: a refusal that names the field,
the value and the fix, and what counts as a number or as a value of a sweep axis."""

import math

from .errors import StudyError


def fail(where, field, value, problem, fix):
    """Refuse: ``<file>: <field> = <value>: <problem>. Fix: <fix>`` (a :class:`StudyError`)."""
    raise StudyError(f"{where}: {field} = {value!r}: {problem}. Fix: {fix}")


def is_number(v):
    """A finite int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def is_int(v):
    """An int (not a bool)."""
    return isinstance(v, int) and not isinstance(v, bool)


def on_axis(value, values):
    """The value of ``values`` that ``value`` names (numbers to round-off, else equal), or None."""
    for v in values:
        if is_number(value) and is_number(v):
            if math.isclose(float(value), float(v), rel_tol=1e-9, abs_tol=1e-12):
                return v
        elif type(value) is type(v) and value == v:
            return v
    return None
