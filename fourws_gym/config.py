"""The one strict config loader: frozen dataclasses from mappings and YAML files.

Every config of the project (vehicle presets, env arguments, the track env's config,
training, RLlib and sweep configs) is a frozen dataclass built by :func:`build` /
:func:`from_dict` / :func:`load_yaml`:

* unknown keys are errors that list the valid ones;
* types are checked: a float field takes any real number (Python or numpy, not a bool), an
  int field an integer (or an integral float such as ``1.0e+6``), a bool field only
  ``true``/``false``, nested dataclasses take mappings (or instances), tuples take lists;
* missing keys take the field's default (``require_all=True``, used for vehicle presets:
  every key must be in the file, except a field marked ``metadata={"optional": True}``, one
  added after files were written, which takes its default), a field without a default must
  be given;
* the dataclass's own ``__post_init__`` range checks run; every error is a
  :class:`ValueError` naming the source, the key path, the value and what is allowed;
* :func:`read_yaml` reads ``1e5`` as the number 100000.0 (YAML 1.2, where PyYAML's YAML 1.1
  resolver reads it as a string); :func:`merge` applies nested overrides.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin, get_type_hints

import numpy as np
import yaml

T = TypeVar("T")

__all__ = [
    "build",
    "check_choice",
    "check_finite",
    "check_int",
    "check_range",
    "check_real",
    "from_dict",
    "is_real",
    "load_yaml",
    "merge",
    "read_yaml",
    "to_dict",
]


# ---- scalar checks ----------------------------------------------------------------------------


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number (int, float or a numpy scalar; not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def check_real(name: str, value: object) -> float:
    """``value`` as a float; ``ValueError`` naming ``name`` unless it is a real number.

    :param name: field name used in the message
    :param value: the value to check
    """
    if not is_real(value):
        hint = " (PyYAML reads 1e5 as a string: write 1.0e+5)" if isinstance(value, str) else ""
        raise ValueError(f"{name}={value!r} must be a number{hint}")
    return float(value)  # type: ignore[arg-type]


def check_finite(name: str, value: float) -> None:
    """Raise ``ValueError`` if ``value`` is NaN or infinite.

    :param name: field name used in the message
    :param value: the value to check
    """
    if not math.isfinite(check_real(name, value)):
        raise ValueError(f"{name}={value!r} must be finite")


def check_range(
    name: str,
    value: float,
    low: float,
    high: float,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> float:
    """Raise ``ValueError`` naming the field, its value and the allowed range; returns the
    value as a float.

    :param name: field name used in the message
    :param value: the value to check (any real number, numpy scalars included)
    :param low: lower bound
    :param high: upper bound
    :param low_inclusive: whether ``low`` itself is allowed
    :param high_inclusive: whether ``high`` itself is allowed
    """
    check_finite(name, value)
    v = float(value)
    ok_low = v >= low if low_inclusive else v > low
    ok_high = v <= high if high_inclusive else v < high
    if not (ok_low and ok_high):
        lo = "<=" if low_inclusive else "<"
        hi = "<=" if high_inclusive else "<"
        raise ValueError(f"{name}={value!r} is out of range; allowed: {low} {lo} {name} {hi} {high}")
    return v


def check_int(name: str, value: object, low: int, high: int) -> int:
    """``value`` as an int in [low, high]; ``ValueError`` naming ``name`` otherwise (a bool
    or a non-integral number is refused)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}={value!r} must be an integer in [{low}, {high}]")
    v = int(value)
    if not (low <= v <= high):
        raise ValueError(f"{name}={value!r} is out of range; allowed: {low} <= {name} <= {high}")
    return v


def check_choice(name: str, value: object, choices: typing.Iterable[Any]) -> Any:
    """``value`` if it is one of ``choices``; ``ValueError`` listing them otherwise."""
    allowed = list(choices)
    if isinstance(value, str | int | float | bool | type(None)) and value in allowed:
        return value
    raise ValueError(f"{name}={value!r} is not valid; valid: {allowed}")


# ---- dataclasses ------------------------------------------------------------------------------


def _convert(value: Any, tp: Any, where: str, require_all: bool) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"{where}={value!r} must be a mapping of {tp.__name__}'s fields (or a {tp.__name__})")
        return _from_mapping(tp, value, where, require_all)
    if origin is typing.Literal:
        return check_choice(where, value, get_args(tp))
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where, require_all)
            except ValueError as exc:
                errors.append(str(exc))
        raise ValueError("; or ".join(errors))
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise ValueError(f"{where}={value!r} must be a mapping")
        args = get_args(tp)
        if len(args) == 2 and args[1] is not Any:
            return {k: _convert(v, args[1], f"{where}.{k}", require_all) for k, v in value.items()}
        return dict(value)
    if origin is list or tp is list:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{where}={value!r} must be a list")
        args = get_args(tp)
        if args:
            return [_convert(v, args[0], f"{where}[{i}]", require_all) for i, v in enumerate(value)]
        return list(value)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ValueError(f"{where}={value!r} must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]", require_all) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{where}={value!r} must have {len(args)} entries")
        return tuple(_convert(v, a, f"{where}[{i}]", require_all) for i, (v, a) in enumerate(zip(value, args)))
    if tp is float:
        return check_real(where, value)
    if tp is int:
        if is_real(value) and not isinstance(value, numbers.Integral):
            f = float(value)
            if math.isfinite(f) and f == int(f):
                return int(f)
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
            raise ValueError(f"{where}={value!r} must be an integer")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool | np.bool_):
            raise ValueError(f"{where}={value!r} must be true or false")
        return bool(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}={value!r} must be a string")
        return value
    if tp is Any or tp is object:
        return value
    raise TypeError(f"{where}: unsupported field type {tp!r}")


def _from_mapping(cls: type[T], data: Mapping[str, Any], where: str, require_all: bool) -> T:
    flds = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ValueError(f"{where}: keys must be strings, got {bad!r}")
    unknown = sorted(set(data) - set(flds))
    if unknown:
        given = ", ".join(f"{k}={data[k]!r}" for k in unknown)
        raise ValueError(
            f"{where}: unknown key(s) {unknown} ({given}) for {cls.__name__}; valid keys: {sorted(flds)}"
        )
    no_default = {
        n for n, f in flds.items()
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    optional = {n for n, f in flds.items() if f.metadata.get("optional", False) and n not in no_default}
    missing = sorted(((set(flds) - optional) if require_all else no_default) - set(data))
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing} for {cls.__name__}")
    hints = get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], f"{where}.{name}" if where else name, require_all)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}" if where else str(exc)) from exc


def from_dict(cls: type[T], data: Mapping[str, Any], source: str = "<dict>", *, require_all: bool = False) -> T:
    """Build the frozen dataclass ``cls`` from ``data``, strictly.

    :param cls: a dataclass type (nested dataclass fields are built recursively)
    :param data: mapping of field names to values
    :param source: name of the origin (file path, argument name) used in error messages
    :param require_all: every field must be present (no defaults taken), except those marked
        ``metadata={"optional": True}``
    :return: the validated instance
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: expected a mapping of {cls.__name__}'s fields, got {type(data).__name__} {data!r}")
    return _from_mapping(cls, data, source, require_all)


def build(cls: type[T], value: object, name: str) -> T:
    """An argument that takes a ``cls`` instance, a mapping of its fields or None (defaults).

    :param cls: the dataclass type
    :param value: None, an instance, or a mapping (strict, defaults honoured)
    :param name: the argument's name for error messages
    """
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        return from_dict(cls, value, name)
    raise ValueError(f"{name}={value!r} must be a {cls.__name__}, a dict of its fields, or None")


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats: ``1e5``, ``1E-3`` and ``.5`` are numbers."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file (``1e5`` is a number); ``ValueError`` naming the file on a read or
    syntax error."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc}") from exc
    try:
        return yaml.load(text, Loader=_Loader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc


def load_yaml(cls: type[T], path: str | Path, *, require_all: bool = False) -> T:
    """Load a YAML file into the dataclass ``cls`` with :func:`from_dict`.

    :param cls: the dataclass type
    :param path: the YAML file
    :param require_all: every field must be in the file
    :return: the validated instance
    """
    data = read_yaml(path)
    return from_dict(cls, data if data is not None else {}, str(path), require_all=require_all)


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` applied: nested mappings merge key by key, anything else
    (lists included) is replaced."""
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def to_dict(obj: Any) -> dict[str, Any]:
    """Turn a (nested) dataclass into plain Python types that round-trip through YAML."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v) if f.init}
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        if isinstance(v, Mapping):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, np.generic):
            return v.item()
        return v

    out = conv(obj)
    assert isinstance(out, dict)
    return out
