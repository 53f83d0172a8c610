"""Errors the engine raises.  Each names what went wrong and how to fix it."""


class SceneError(ValueError):
    """A scene (or study) field has a bad value.

    ``field`` is the dotted path of the field (``"protocol.rate"``), ``value`` the offending
    value and ``fix`` a sentence telling the user what to do instead.
    """

    def __init__(self, field, value, problem, fix):
        self.field = field
        self.value = value
        self.problem = problem
        self.fix = fix
        super().__init__(f"{field} = {value!r}: {problem}. Fix: {fix}")


class PlacementError(SceneError):
    """The requested packing cannot be built (chain does not fit, overlaps its image, ...)."""


class InstabilityError(RuntimeError):
    """The integration blew up.  A partial result is never returned as data.

    Carries the step and strain at which it was detected, the reason and a suggested dt.
    """

    def __init__(self, reason, step, strain, dt, suggested_dt):
        self.reason = reason
        self.step = int(step)
        self.strain = float(strain)
        self.dt = float(dt)
        self.suggested_dt = float(suggested_dt)
        super().__init__(
            f"simulation became unstable ({reason}) at step {self.step}, strain {self.strain:.6g} "
            f"with dt = {self.dt:.6g}; rerun with numerics.dt <= {self.suggested_dt:.3g}"
        )
