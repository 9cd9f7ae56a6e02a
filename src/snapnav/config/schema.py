"""Typed YAML ↔ frozen config dataclasses: one strict :mod:`cattrs` converter.

:func:`from_mapping` builds any config dataclass (``NavigatorConfig`` and everything nested in it,
``JoyMapping``, ``DepthModel``, …) from parsed YAML; :func:`to_plain` is its inverse. cattrs does
the recursion over the dataclass fields, optionals and containers and records where each error
happened; the hooks here make it strict, as a hand-edited file needs:

- an integer is accepted where a number is expected, but not a string; ``true``/``false`` only
  for a ``bool``; a list must be a list (a string is not a list of characters);
- ``Literal`` and enum fields take one of their values (an enum also its member's name);
- unknown keys are errors with a did-you-mean hint; a missing section (``homing: null``) keeps
  the defaults; the class's own ``__post_init__`` validation runs.

The first error becomes one :class:`snapnav.errors.ConfigError` naming the dotted key path::

    homing.ransac_max_iterations: expected an integer, got 'many'
    arbiter.limits: LimitsConfig.max_vx_mps must be > 0, got -1.0
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import cattrs
import numpy as np
from cattrs.cols import homogenous_tuple_structure_factory, list_structure_factory
from cattrs.errors import AttributeValidationNote, ForbiddenExtraKeysError, IterableValidationNote
from cattrs.gen import make_dict_structure_fn, make_hetero_tuple_structure_fn
from cattrs.gen import mapping_structure_factory as _mapping_factory

from snapnav.errors import ConfigError, SnapnavError, describe, did_you_mean

T = TypeVar("T")
Hook = Callable[[Any, Any], Any]


class _TypeMismatchError(ValueError):
    """A value that does not fit its field's type; the message says what was expected."""


def _expect(ok: bool, expected: str, value: Any) -> None:
    if not ok:
        raise _TypeMismatchError(f"expected {expected}, got {describe(value)}")


def _bool(value: Any, _: Any) -> bool:
    _expect(isinstance(value, bool), "true or false", value)
    return bool(value)


def _int(value: Any, _: Any) -> int:
    _expect(isinstance(value, int) and not isinstance(value, bool), "an integer", value)
    return int(value)


def _float(value: Any, _: Any) -> float:
    _expect(isinstance(value, int | float) and not isinstance(value, bool), "a number", value)
    return float(value)


def _str(value: Any, _: Any) -> str:
    _expect(isinstance(value, str), "a string", value)
    return str(value)


def _path(value: Any, _: Any) -> Path:
    _expect(isinstance(value, str), "a file path", value)
    return Path(value)


def _array(value: Any, _: Any) -> np.ndarray[Any, np.dtype[np.float64]]:
    if not isinstance(value, str | bytes | Mapping) and value is not None:
        try:
            return np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            pass
    raise _TypeMismatchError(f"expected a list of numbers, got {describe(value)}")


def _literal(tp: Any) -> Hook:
    choices = get_args(tp)

    def hook(value: Any, _: Any) -> Any:
        if any(value == c and type(value) is type(c) for c in choices):
            return value
        hint = did_you_mean(value, [str(c) for c in choices]) if isinstance(value, str) else ""
        names = " or ".join(repr(c) for c in choices)
        raise _TypeMismatchError(
            f"must be {names}, got {describe(value)}" + (hint if "did you mean" in hint else "")
        )

    return hook


def _enum(tp: type[enum.Enum]) -> Hook:
    def hook(value: Any, _: Any) -> enum.Enum:
        for member in tp:
            named = isinstance(value, str) and value.lower() == member.name.lower()
            if value == member.value or named:
                return member
        names = " or ".join(repr(m.value) for m in tp)
        raise _TypeMismatchError(f"must be {names}, got {describe(value)}")

    return hook


def _sequence(tp: Any, conv: cattrs.Converter) -> Hook:
    """Tuples and lists: a YAML list, of the right length for a fixed-size tuple."""
    args = get_args(tp)
    fixed = (get_origin(tp) or tp) is tuple and bool(args) and args[-1] is not Ellipsis
    if fixed:
        inner = make_hetero_tuple_structure_fn(tp, conv)
    elif (get_origin(tp) or tp) is tuple:
        inner = homogenous_tuple_structure_factory(tp, conv)
    else:
        inner = list_structure_factory(tp, conv)

    def hook(value: Any, _: Any) -> Any:
        _expect(isinstance(value, list | tuple), "a list", value)
        if fixed and len(value) != len(args):
            raise _TypeMismatchError(f"expected a list of {len(args)} items, got {len(value)}")
        return inner(value, tp)

    return hook


def _mapping(tp: Any, conv: cattrs.Converter) -> Hook:
    inner = _mapping_factory(tp, conv)

    def hook(value: Any, _: Any) -> Any:
        _expect(isinstance(value, Mapping), "a mapping", value)
        return inner({str(k): v for k, v in value.items()}, tp)

    return hook


def _dataclass(cls: type, conv: cattrs.Converter) -> Hook:
    """A config class from a mapping (``null``: all defaults), unknown keys forbidden."""
    inner: Hook = make_dict_structure_fn(cls, conv, _cattrs_forbid_extra_keys=True)

    def hook(value: Any, _: Any) -> Any:
        if value is None:
            value = {}
        _expect(isinstance(value, Mapping), f"a mapping of {cls.__name__} fields", value)
        return inner({str(k): v for k, v in value.items()}, cls)

    return hook


def _origin_is(*types: Any) -> Callable[[Any], bool]:
    return lambda tp: (get_origin(tp) or tp) in types


def _converter() -> cattrs.Converter:
    conv = cattrs.Converter(detailed_validation=True)
    for tp, hook in ((bool, _bool), (int, _int), (float, _float), (str, _str), (Path, _path)):
        conv.register_structure_hook(tp, hook)
    conv.register_structure_hook_func(_origin_is(np.ndarray), _array)
    conv.register_structure_hook_factory(_origin_is(Literal), _literal)
    conv.register_structure_hook_factory(
        lambda tp: isinstance(tp, type) and issubclass(tp, enum.Enum), _enum
    )
    conv.register_structure_hook_factory(_origin_is(tuple, list), _sequence)
    conv.register_structure_hook_factory(_origin_is(dict, Mapping), _mapping)
    conv.register_structure_hook_factory(dataclasses.is_dataclass, _dataclass)
    return conv


_CONVERTER = _converter()


def configurable_fields(cls: type) -> list[dataclasses.Field[Any]]:
    """The fields of a config dataclass that a file can set (``init=True``)."""
    return [f for f in dataclasses.fields(cls) if f.init]


def _join(path: str, key: object) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def _config_error(exc: BaseException, path: str) -> ConfigError:
    """The first error of cattrs' error tree as a :class:`ConfigError` with its key path."""
    while isinstance(exc, BaseExceptionGroup):
        exc = exc.exceptions[0]
        for note in getattr(exc, "__notes__", ()):
            if isinstance(note, AttributeValidationNote):
                path = _join(path, note.name)
            elif isinstance(note, IterableValidationNote):
                path = _join(path, note.index)
    where = path or "(top level)"
    if isinstance(exc, ForbiddenExtraKeysError):
        key = sorted(exc.extra_fields)[0]
        known = [f.name for f in configurable_fields(exc.cl)]
        return ConfigError(f"{_join(path, key)}: unknown key{did_you_mean(key, known)}")
    if isinstance(exc, KeyError):
        return ConfigError(f"{where}: missing required key")
    if isinstance(exc, SnapnavError | ValueError | TypeError):
        return ConfigError(f"{where}: {exc}")
    raise exc


def from_mapping(cls: type[T], data: Any, path: str = "") -> T:
    """An instance of the dataclass ``cls`` from a parsed YAML mapping, type-checked recursively.

    Missing keys keep their defaults; unknown keys are rejected with a did-you-mean; the class's
    own validation (``__post_init__``) runs and its message is prefixed with the key path.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"{cls!r} is not a dataclass")
    try:
        return _CONVERTER.structure(data, cls)
    except Exception as exc:
        raise _config_error(exc, path) from exc


def to_plain(value: Any) -> Any:
    """A YAML-safe plain value (dict, list, str, number, bool, None) of a config value."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in configurable_fields(type(value))}
    if isinstance(value, enum.Enum):
        return to_plain(value.value)
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_plain(v) for v in value]
    return value
