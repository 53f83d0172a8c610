"""Strict conversion between frozen dataclasses and plain dicts of builtins.

Scenes are declared as nested frozen dataclasses.  ``from_dict`` builds one from a dict (as read
from TOML or JSON), refusing unknown keys (with the nearest valid key suggested) and wrong types
(naming the field and the expected type).  ``to_dict`` is its inverse and gives only builtins,
so that a scene can be hashed and written into a results file.
"""

import dataclasses
import difflib
import math
import textwrap
import typing
from dataclasses import dataclass
from typing import Callable, Optional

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
    declared = getattr(cls, "declared", {})
    hints.update({name: d.type for name, d in declared.items()})
    names = names_of(cls)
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


#: field metadata: the preparation (placement, FIRE) reads this field, so it is part of the
#: prepared packing's identity (:func:`packing_fields`); a nested table so marked contributes
#: its own fields so marked.  ``tests/engine/test_packing.py`` records what the preparation
#: reads and checks every such field is marked.
PACKING = {"packing": True}
#: PACKING and ADDITIVE
PACKING_ADDITIVE = {"omit_if_default": True, "packing": True}


def packing_fields(obj):
    """The part of ``to_dict(obj)`` that determines a prepared packing: the fields marked
    :data:`PACKING` (and the declared fields that shape the packing), nested tables by their own
    marked fields, and None for a table whose ``active`` is false (a scene without chains)."""
    if getattr(obj, "active", True) is False:
        return None
    out = {}
    for f in dataclasses.fields(obj):
        if not f.init or not f.metadata.get("packing") or _omitted(obj, f):
            continue
        v = getattr(obj, f.name)
        out[f.name] = packing_fields(v) if dataclasses.is_dataclass(v) else to_dict(v)
    out.update({name: to_dict(v) for name, v in _declared_items(obj, packing=True)})
    return out


def _default(f):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _omitted(obj, f):
    if f.metadata.get("declared"):  # the declared fields' values: written as fields of their own
        return True
    return f.metadata.get("omit_if_default") and getattr(obj, f.name) == _default(f)


def to_dict(obj):
    """The inverse of :func:`from_dict`: a dict of builtins (tuples become lists).  Fields marked
    :data:`ADDITIVE` are left out at their default."""
    if dataclasses.is_dataclass(obj):
        out = {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)
               if f.init and not _omitted(obj, f)}
        out.update({name: to_dict(value) for name, value in _declared_items(obj)})
        return out
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def field_paths(cls, prefix=""):
    """Every settable dotted path of a (nested) dataclass, for suggestions in error messages."""
    hints = typing.get_type_hints(cls)
    out = [f"{prefix}{name}" for name in getattr(cls, "declared", {})]
    for f in dataclasses.fields(cls):
        if f.metadata.get("declared"):
            continue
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


# -- fields declared by registered parts -------------------------------------------------------
#
# A force term owns its scene fields: it declares them into a table of the scene (``Chains``)
# with :func:`declare`, and the table -- made :func:`extensible` -- accepts, converts, checks,
# stores, hashes and documents them as it does its own.  Their values are kept in the table's
# hidden ``declared_values`` field (sorted (name, value) pairs, defaults dropped, so that equal
# tables compare equal); ``table.name`` reads one.  They are written into dicts as fields of the
# table, left out at their default, so a term moved out of the table's class body keeps every
# hash.


@dataclass(frozen=True)
class Declared:
    """One scene field declared by a registered part (a force term) into a scene's table.

    name      the key in the table (``bending`` of ``chains``: ``chains.bending``).
    type      float, int, bool or str (Optional[...] for a field that is unset by default).
    default   its value when not given; at it, the field is left out of dicts and hashes (the
              field is ADDITIVE: its default must reproduce the behaviour without the part).
    doc       what it means, its units and the reason for its default (added to the table's
              docstring, so it is in ``help()`` and the API reference).
    check     ``check(value, table)``: raise :class:`SceneError` (use :func:`require`) for a
              value the part refuses; None: any value of the type.
    packing   whether the preparation (placement, FIRE) reads it: then it is part of the
              prepared packing's identity (:func:`packing_fields`).  None: the registering
              part decides (a force term: whether FIRE includes it, ``Term.in_relax``).
    additive  left out of dicts at its default (True, the rule for a field added after results
              were first stored); False: always written (an observable stored since the start).
    owner     the part's name, for messages.
    """

    name: str
    type: object
    default: object
    doc: str
    check: Optional[Callable] = None
    packing: Optional[bool] = None
    additive: bool = True
    owner: str = ""


#: the hidden field of an extensible table
DECLARED_VALUES = "declared_values"


def extensible(cls):
    """Class decorator (after ``@dataclass(frozen=True)``, whose last field must be
    ``declared_values: tuple = field(default=(), metadata=fields.DECLARED)``): let registered
    parts declare fields into the table (:func:`declare`).  The table's constructor and
    ``dataclasses.replace`` take them as keywords, ``table.name`` reads them (their default when
    not given), and its ``__post_init__`` should call :func:`check_declared`."""
    cls.declared = {}
    init = cls.__init__

    def __init__(self, *args, **kwargs):
        values = dict(kwargs.pop(DECLARED_VALUES, ()))
        for name in [k for k in kwargs if k in cls.declared]:
            values[name] = kwargs.pop(name)
        kept = []
        for name, value in values.items():
            d = cls.declared.get(name)
            if d is None:  # a part no longer registered (a test's): its value is kept as given
                kept.append((name, value))
                continue
            value = _convert(d.type, value, name)
            if value != d.default:
                kept.append((name, value))
        init(self, *args, **kwargs, **{DECLARED_VALUES: tuple(sorted(kept))})

    def __getattr__(self, name):
        if name.startswith("__") or name == DECLARED_VALUES:
            raise AttributeError(name)
        d = cls.declared.get(name)
        if d is None:
            raise AttributeError(f"{cls.__name__!r} object has no attribute {name!r}")
        return dict(object.__getattribute__(self, DECLARED_VALUES)).get(name, d.default)

    base_repr = cls.__repr__

    def __repr__(self):
        given = ", ".join(f"{name}={value!r}" for name, value in getattr(self, DECLARED_VALUES))
        text = base_repr(self)
        return text if not given else text[:-1] + (", " if text[-2] != "(" else "") + given + ")"

    __init__.__doc__ = init.__doc__
    cls.__init__ = __init__
    cls.__getattr__ = __getattr__
    cls.__repr__ = __repr__
    cls.__base_doc__ = cls.__doc__
    return cls


#: field metadata of an extensible table's hidden ``declared_values`` field
DECLARED = {"declared": True}


def declare(table, d):
    """Declare field ``d`` (:class:`Declared`) into the :func:`extensible` table class ``table``;
    returns it.  A name the table or another part has already is refused."""
    if not hasattr(table, "declared"):
        raise TypeError(f"{table.__name__} does not take declared fields")
    if d.name in table.declared or d.name in {f.name for f in dataclasses.fields(table)}:
        raise ValueError(f"{table.__name__} has a field named {d.name!r} already")
    table.declared[d.name] = d
    _document(table)
    return d


def undeclare(table, name):
    """Remove a declared field (a test's own part, after the test)."""
    table.declared.pop(name)
    _document(table)


def _document(table):
    lines = []
    for d in table.declared.values():
        doc = " ".join(d.doc.split()) + (f" (declared by ``{d.owner}``)" if d.owner else "")
        lines.append(textwrap.fill(doc, 100, initial_indent=f"    {d.name:14s} ", subsequent_indent=" " * 19))
    table.__doc__ = (table.__base_doc__ or "").rstrip() + "\n\n" + "\n".join(lines) + "\n"


def check_declared(table):
    """Run the checks of the fields declared into ``table`` (call it from ``__post_init__``)."""
    for d in type(table).declared.values():
        if d.check is not None:
            d.check(getattr(table, d.name), table)


def _declared_items(obj, packing=False):
    """[(name, value)] of the declared fields of ``obj`` that its dict holds (``packing``: those
    that shape the packing), in declaration order, then any of a part no longer registered."""
    declared = getattr(type(obj), "declared", None)
    if declared is None:
        return []
    given = dict(getattr(obj, DECLARED_VALUES))
    out = []
    for name, d in declared.items():
        if (packing and not d.packing) or (d.additive and name not in given):
            continue
        out.append((name, given.get(name, d.default)))
    out += [(name, v) for name, v in given.items() if name not in declared and not packing]
    return out


def names_of(cls_or_obj):
    """The settable field names of a table (its own and the declared ones), in order."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    own = [f.name for f in dataclasses.fields(cls) if f.init and not f.metadata.get("declared")]
    return own + list(getattr(cls, "declared", {}))


def is_omitted(obj, name):
    """Whether field ``name`` of table ``obj`` is left out of its dict (an ADDITIVE field, or a
    declared one, at its default)."""
    d = getattr(type(obj), "declared", {}).get(name)
    if d is not None:
        return d.additive and getattr(obj, name) == d.default
    return bool(_omitted(obj, {f.name: f for f in dataclasses.fields(obj)}[name]))
