"""Strict conversion between frozen dataclasses and plain dicts of builtins.

Scenes are declared as nested frozen dataclasses.  ``from_dict`` builds one from a dict (as read
from TOML or JSON), refusing unknown keys (with the nearest valid key suggested) and wrong types
(naming the field and the expected type).  ``to_dict`` is its inverse and gives only builtins,
so that a scene can be hashed and written into a results file.
"""

import dataclasses
import difflib
import math
import typing

from .errors import SceneError

_TYPE_WORDS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _describe(tp):
    origin = typing.get_origin(tp)
    if origin is typing.Union:
        return " or ".join(_describe(a) for a in typing.get_args(tp) if a is not type(None)) + " (or omitted)"
    if origin in (tuple, list):
        return "a list"
    if dataclasses.is_dataclass(tp):
        return "a table of fields"
    return _TYPE_WORDS.get(tp, getattr(tp, "__name__", str(tp)))


def _convert(tp, value, path):
    origin = typing.get_origin(tp)
    if origin is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None or value is False:  # TOML has no null: `= false` switches it off
            return None
        return _convert(args[0], value, path)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise SceneError(path, value, f"expected {_describe(tp)}", f"write {path} as a table of its fields")
        return from_dict(tp, value, path)
    if origin in (tuple, list):
        (item_tp, *rest) = typing.get_args(tp) or (object,)
        if not isinstance(value, (list, tuple)):
            raise SceneError(path, value, "expected a list", f"write {path} as a list, e.g. [{value!r}]")
        return tuple(_convert(item_tp, v, f"{path}[{k}]") for k, v in enumerate(value))
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise SceneError(path, value, "expected true or false", f"set {path} = true or false")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, value, "expected an integer", f"set {path} to a whole number")
        if isinstance(value, float) and not value.is_integer():
            raise SceneError(path, value, "expected an integer", f"set {path} to a whole number")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, value, "expected a number", f"set {path} to a number")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(path, value, "must be finite", f"set {path} to a finite number")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(path, value, "expected a string", f'set {path} = "..." (quoted)')
        return value
    return value


def from_dict(cls, data, path=""):
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong types raise SceneError."""
    if not isinstance(data, dict):
        raise SceneError(path or cls.__name__, data, "expected a table", "write it as a table of fields")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    kwargs = {}
    for key, value in data.items():
        where = f"{path}.{key}" if path else key
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.5)
            fix = f"did you mean '{close[0]}'?" if close else f"valid keys here are: {', '.join(names)}"
            raise SceneError(where, value, "unknown key", fix)
        kwargs[key] = _convert(hints[key], value, where)
    try:
        return cls(**kwargs)
    except SceneError as err:
        if path and not err.field.startswith(path):
            raise SceneError(f"{path}.{err.field}", err.value, err.problem, err.fix) from None
        raise


#: field metadata for a field added after scenes were first hashed, whose default reproduces the
#: behaviour from before it existed: at that default it is left out of the dict (and so of every
#: hash), so that results stored before the field existed stay valid.  Never give it to a field
#: whose default changes what runs.
ADDITIVE = {"omit_if_default": True}


#: field metadata for an ADDITIVE field that does not change the prepared packing (a rule applied
#: only while shearing): :func:`prepared_fields` leaves it out of the packing's identity, so runs
#: that differ only in it share one prepared sample.
RUN_ONLY = {"omit_if_default": True, "prepared": False}


#: field metadata: the preparation (placement, FIRE) reads this field, so it is part of the
#: prepared packing's identity (:func:`packing_fields`); a nested table so marked contributes
#: its own fields so marked.  ``tests/engine/test_packing.py`` records what the preparation
#: reads and checks every such field is marked.
PACKING = {"packing": True}
#: PACKING and ADDITIVE
PACKING_ADDITIVE = {"omit_if_default": True, "packing": True}


def packing_fields(obj):
    """The part of ``to_dict(obj)`` that determines a prepared packing: the fields marked
    :data:`PACKING`, nested tables by their own marked fields, and None for a table whose
    ``active`` is false (a scene without chains)."""
    if getattr(obj, "active", True) is False:
        return None
    out = {}
    for f in dataclasses.fields(obj):
        if not f.init or not f.metadata.get("packing") or _omitted(obj, f):
            continue
        v = getattr(obj, f.name)
        out[f.name] = packing_fields(v) if dataclasses.is_dataclass(v) else to_dict(v)
    return out


def _default(f):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _omitted(obj, f):
    return f.metadata.get("omit_if_default") and getattr(obj, f.name) == _default(f)


def to_dict(obj):
    """The inverse of :func:`from_dict`: a dict of builtins (tuples become lists).  Fields marked
    :data:`ADDITIVE` are left out at their default."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.init and not _omitted(obj, f)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def field_paths(cls, prefix=""):
    """Every settable dotted path of a (nested) dataclass, for suggestions in error messages."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        p = f"{prefix}{f.name}"
        tp = hints[f.name]
        if typing.get_origin(tp) is typing.Union:
            tp = [a for a in typing.get_args(tp) if a is not type(None)][0]
        if dataclasses.is_dataclass(tp):
            out.extend(field_paths(tp, p + "."))
        else:
            out.append(p)
    return out


def coerce_tables(obj, path=""):
    """Let Python callers pass plain dicts for nested tables: ``PulledChainScene(observables=
    {"force": {"every": 5.0}})`` is converted (strictly, as :func:`from_dict` does) in place, at
    any depth; a value of the wrong kind for a table raises SceneError naming the field."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        tp = hints[f.name]
        if typing.get_origin(tp) is typing.Union:
            tp = [a for a in typing.get_args(tp) if a is not type(None)][0]
        if not dataclasses.is_dataclass(tp):
            continue
        value, where = getattr(obj, f.name), f"{path}{f.name}"
        if isinstance(value, dict):
            object.__setattr__(obj, f.name, from_dict(tp, value, where))
        elif isinstance(value, tp):
            coerce_tables(value, where + ".")
        elif value is not None:
            raise SceneError(where, value, f"expected {_describe(tp)}",
                             f"pass a dict or an engine.{tp.__name__}(...)")


def require(cond, field, value, problem, fix, error=SceneError):
    if not cond:
        raise error(field, value, problem, fix)


class SceneDict:
    """Mixin for scene kinds: the dict round trip, with ``kind`` naming the scene class."""

    kind = "scene"

    def to_dict(self):
        d = to_dict(self)
        d["kind"] = self.kind
        return d

    @classmethod
    def from_dict(cls, data):
        data = dict(data)
        kind = data.pop("kind", cls.kind)
        if kind != cls.kind:
            raise SceneError("kind", kind, f"this is not a {cls.kind} scene", f'use kind = "{cls.kind}"')
        return from_dict(cls, data)
