"""Typed configuration: declared limits, and frozen dataclasses built from nested dicts or YAML.

Every config in the project is a frozen dataclass that validates itself in ``__post_init__``.
A field declares the values it accepts where it is defined, with :func:`bounded`,
:func:`one_of` or :func:`drawn`, and :func:`check_limits` checks them all; the scenario
reference (``docs/scenarios.md``) and the property-based tests read the same declarations.
``from_dict`` builds a config from plain data (a YAML file, a user's override) and reports any
unknown key or bad value with its dotted path, e.g. ``scenario.field.row_spacing``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Collection
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from cropnav_gym import shipped
from cropnav_gym.errors import UnreadableFileError, read_user_text, short_repr

T = TypeVar("T")

#: Key of a field's :class:`Limits` in its ``dataclasses.field`` metadata.
LIMITS = "limits"
#: The "default" of a field that has none: the key must be given.
REQUIRED: Any = dataclasses.MISSING


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message names it by its dotted path."""


class ConfigFileNotFoundError(ConfigError, FileNotFoundError):
    """A config file that was named does not exist."""


class FieldError(ValueError):
    """A config field's value is wrong: ``key`` names the field, ``reason`` says why.

    ``key`` is relative to the config that raised it (``rate``, ``rows_per_plot[1]``,
    ``sensors.imu.rate``; empty for the config as a whole), so that :func:`from_dict` can put
    the config's own dotted path in front of it.
    """

    def __init__(self, key: str, reason: str | None = None) -> None:
        if reason is None:
            # rebuilt from its message alone, as Gymnasium's async vector env re-raises a
            # worker's error: the whole message is the reason
            key, reason = "", key
        super().__init__(f"{key}: {reason}" if key else reason)
        self.key = key
        self.reason = reason

    def __reduce__(self) -> tuple[type[FieldError], tuple[str, str]]:
        # an error raised in a vector env's worker process crosses a pipe: pickle both fields
        return type(self), (self.key, self.reason)


@dataclasses.dataclass(frozen=True)
class Ref:
    """A limit that is an earlier field of the same config, times ``scale``."""

    field: str
    scale: float = 1.0

    def __str__(self) -> str:
        return self.field if self.scale == 1.0 else f"{number_text(self.scale)} × {self.field}"


Bound = float | Ref


@dataclasses.dataclass(frozen=True)
class Limits:
    """The values a config field accepts.

    A number, or each number of a tuple, must be finite and lie between ``low`` and ``high``
    (closed ends unless ``low_open`` / ``high_open``); a limit is a number, a :class:`Ref` to
    an earlier field, or a tuple of those of which the tightest applies. A string, or each
    string of a tuple, must be one of ``choices`` (a ``Literal`` annotation gives its own).
    A tuple of any length holds ``items`` = (min, max) entries; an ``ordered`` pair is a range
    (low, high) with low <= high. ``source`` names the key whose limits these are, for a range
    that draws that key; ``note`` states, for the reference, a relation to other keys that the
    config checks in code.
    """

    low: Bound | tuple[Bound, ...] = -math.inf
    high: Bound | tuple[Bound, ...] = math.inf
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    items: tuple[int, int | None] | None = None
    ordered: bool = False
    source: str = ""
    note: str = ""

    def interval(self, config: Any = None) -> str:
        """``[low, high]`` with open ends as ``(``, ``)``; with ``config``, each reference is
        followed by its value there (``0.5 × plant_spacing = 0.085``)."""
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        low, high = self._text(self.low, config, "max"), self._text(self.high, config, "min")
        return f"{left}{low}, {high}{right}"

    @staticmethod
    def _text(bound: Bound | tuple[Bound, ...], config: Any, tightest: str) -> str:
        bounds = bound if isinstance(bound, tuple) else (bound,)
        parts = []
        for one in bounds:
            if isinstance(one, Ref):
                value = f" = {number_text(_resolve(one, config))}" if config is not None else ""
                parts.append(f"{one}{value}")
            else:
                parts.append(number_text(one))
        return parts[0] if len(parts) == 1 else f"{tightest}({', '.join(parts)})"

    def references(self) -> list[str]:
        """The fields that the limits refer to."""
        bounds = [self.low, self.high]
        flat = [b for bound in bounds for b in (bound if isinstance(bound, tuple) else (bound,))]
        return [b.field for b in flat if isinstance(b, Ref)]


def number_text(value: float) -> str:
    """A limit or value as the reference and the messages print it (six significant digits)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        return repr(value)
    if isinstance(value, int | np.integer) or math.isinf(value) or math.isnan(value):
        return str(value)
    text = repr(float(value))
    return text if len(text) <= 10 else f"{value:.6g}"


def bounded(
    default: Any,
    low: Bound | tuple[Bound, ...] = -math.inf,
    high: Bound | tuple[Bound, ...] = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    items: tuple[int, int | None] | None = None,
    ordered: bool = False,
    note: str = "",
) -> Any:
    """A dataclass field whose number (or each number of its tuple) lies in [low, high].

    Without limits the number need only be finite.
    """
    limits = Limits(
        low=low,
        high=high,
        low_open=low_open,
        high_open=high_open,
        items=items,
        ordered=ordered,
        note=note,
    )
    return dataclasses.field(default=default, metadata={LIMITS: limits})


def one_of(
    default: Any, choices: Collection[str], *, items: tuple[int, int | None] | None = None
) -> Any:
    """A dataclass field whose string (or each string of its tuple) is one of ``choices``."""
    limits = Limits(choices=tuple(choices), items=items)
    return dataclasses.field(default=default, metadata={LIMITS: limits})


def drawn(default: Any, cls: type, name: str, source: str, **overrides: Any) -> Any:
    """A dataclass field holding the range a parameter is drawn from: a (low, high) pair whose
    both ends lie within the limits of field ``name`` of ``cls`` (called ``source`` in
    messages), or for a string parameter a non-empty tuple of its choices. ``overrides``
    replace some of those limits (say a lower ``low``)."""
    target = limits_of(cls, name)
    if target is None or target.references():
        raise TypeError(f"{cls.__name__}.{name} declares no fixed limits to draw within")
    if target.choices is not None:
        limits = dataclasses.replace(target, items=(1, None), source=source)
    else:
        limits = dataclasses.replace(target, items=None, ordered=True, source=source)
    limits = dataclasses.replace(limits, **overrides)
    return dataclasses.field(default=default, metadata={LIMITS: limits})


def limits_of(cls: type, name: str) -> Limits | None:
    """The limits declared for field ``name`` of the dataclass ``cls``, if any."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata.get(LIMITS)
    raise KeyError(f"{cls.__name__} has no field {name!r}")


@functools.cache
def type_hints(cls: type) -> dict[str, Any]:
    """The resolved annotations of a dataclass (cached: they are read at every validation)."""
    return typing.get_type_hints(cls)


def check_limits(config: Any) -> None:
    """Check every field of the dataclass instance ``config`` that declares :class:`Limits`
    or has a ``Literal`` type, in the order of definition.

    Raises:
        FieldError: naming the first field whose value is outside its limits.
    """
    hints = type_hints(type(config))
    for f in dataclasses.fields(config):
        limits = f.metadata.get(LIMITS)
        hint = hints[f.name]
        if limits is None and typing.get_origin(hint) is not typing.Literal:
            continue
        _check_value(f.name, getattr(config, f.name), hint, limits or Limits(), config)


def _check_value(key: str, value: Any, hint: Any, limits: Limits, config: Any) -> None:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is tuple:
        if not isinstance(value, tuple | list):
            raise FieldError(key, f"expected a list, got {short_repr(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            element_hints = [args[0]] * len(value)
        elif len(args) != len(value):
            raise FieldError(key, f"expected {len(args)} values, got {len(value)}")
        else:
            element_hints = list(args)
        if limits.items is not None:
            least, most = limits.items
            if len(value) < least or (most is not None and len(value) > most):
                if most is None:
                    wanted = "must not be empty" if least == 1 else f"needs {least} or more entries"
                else:
                    wanted = f"needs {least} to {most} entries"
                raise FieldError(key, f"{wanted}, got {len(value)}")
        for i, (item, item_hint) in enumerate(zip(value, element_hints, strict=True)):
            if limits.ordered and len(value) == 2:
                where, what = key, ("low end", "high end")[i]
            else:
                where, what = f"{key}[{i}]", ""
            _check_scalar(where, item, item_hint, limits, config, what)
        if limits.ordered and len(value) == 2 and value[0] > value[1]:
            raise FieldError(key, f"must be (low, high) with low <= high, got {tuple(value)}")
        return
    _check_scalar(key, value, hint, limits, config, "")


def _check_scalar(key: str, value: Any, hint: Any, limits: Limits, config: Any, what: str) -> None:
    prefix = f"{what}: " if what else ""
    source = f" (the limits of {limits.source})" if limits.source else ""
    if typing.get_origin(hint) is typing.Literal:
        choices: tuple[Any, ...] | None = typing.get_args(hint)
    else:
        choices = limits.choices
    if choices is not None:
        if value not in choices:
            allowed = ", ".join(map(str, choices))
            got = short_repr(value)
            raise FieldError(key, f"{prefix}must be one of {allowed}{source}, got {got}")
        return
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise FieldError(key, f"{prefix}expected an integer, got {short_repr(value)}")
    elif hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise FieldError(key, f"{prefix}expected a number, got {short_repr(value)}")
        if not math.isfinite(value):
            raise FieldError(key, f"{prefix}must be a finite number, got {value!r}")
    else:
        return
    low = _tightest(limits.low, config, max)
    high = _tightest(limits.high, config, min)
    too_low = value <= low if limits.low_open else value < low
    too_high = value >= high if limits.high_open else value > high
    if too_low or too_high:
        interval = limits.interval(config if limits.references() else None)
        raise FieldError(key, f"{prefix}must be in {interval}{source}, got {value!r}")


def _resolve(ref: Ref, config: Any) -> float:
    return ref.scale * getattr(config, ref.field)


def _tightest(bound: Bound | tuple[Bound, ...], config: Any, pick: Any) -> float:
    bounds = bound if isinstance(bound, tuple) else (bound,)
    return pick(_resolve(b, config) if isinstance(b, Ref) else b for b in bounds)


def check_range(
    name: str,
    value: float,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """Raise :class:`FieldError` naming ``name`` unless ``low <= value <= high`` (and finite)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FieldError(name, f"must be a finite number, got {value!r}")
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if too_low or too_high:
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        raise FieldError(name, f"must be in {left}{low}, {high}{right}, got {value!r}")


def from_dict(cls: type[T], data: dict[str, Any] | None, path: str = "") -> T:
    """Build the dataclass ``cls`` from nested plain data, checking keys and types."""
    data = {} if data is None else data
    where = path or cls.__name__
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {short_repr(data)}")
    strange = [key for key in data if not isinstance(key, str)]
    if strange:
        raise ConfigError(f"{where}: keys must be strings, got {short_repr(strange[0])}")
    hints = type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    known = {f.name for f in fields}
    unknown = sorted(set(data) - known)
    if unknown:
        keys = ", ".join(f"{path + '.' if path else ''}{k}" for k in unknown)
        raise ConfigError(f"unknown key(s) {keys}; {where} accepts: {', '.join(sorted(known))}")
    required = [
        f.name
        for f in fields
        if f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
        and f.name not in data
    ]
    if required:
        raise ConfigError(f"{where}: missing key(s) {', '.join(required)}")
    kwargs = {
        key: _convert(hints[key], value, f"{path + '.' if path else ''}{key}")
        for key, value in data.items()
    }
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except FieldError as err:
        if not path:
            raise ConfigError(str(err)) from err
        key = f"{path}.{err.key}" if err.key else path
        raise ConfigError(f"{key}: {err.reason}") from err
    except (TypeError, ValueError) as err:
        if not path:
            raise ConfigError(str(err)) from err
        # a plain message that starts with the class name ("GnssSpec.rate must be ...")
        text = str(err).removeprefix(f"{cls.__name__}.")
        raise ConfigError(f"{path}.{text}") from err


def _convert(hint: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        if dataclasses.is_dataclass(value):
            return value
        return from_dict(hint, value, path)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [arg for arg in args if arg is not type(None)]
        if len(options) == 1:
            # an optional value: its own error says best what is wrong
            return _convert(options[0], value, path)
        errors = []
        for arg in options:
            try:
                return _convert(arg, value, path)
            except (ConfigError, TypeError, ValueError) as err:
                errors.append(str(err))
        raise ConfigError(
            f"{path}: {short_repr(value)} matches none of {hint}: {'; '.join(errors)}"
        )
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: must be one of {list(args)}, got {short_repr(value)}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {short_repr(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
        return tuple(
            _convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {short_repr(value)}")
        return {k: _convert(args[1], v, f"{path}.{k}") for k, v in value.items()}
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {short_repr(value)}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {short_repr(value)}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {short_repr(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {short_repr(value)}")
        return value
    return value


def to_dict(config: Any) -> dict[str, Any]:
    """Plain nested data (tuples become lists) that ``from_dict`` turns back into ``config``."""

    def plain(value: Any) -> Any:
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return value

    return plain(dataclasses.asdict(config))


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``override``, recursing into nested mappings."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


#: [bytes] Largest YAML file read: a scenario, a stack config or a recipe is a few kB.
MAX_YAML_BYTES = 2**21
#: Most values a YAML file may hold once its aliases are expanded: an alias repeats what its
#: anchor holds, so that a file of a few lines can stand for billions of values ("billion
#: laughs") that every later walk over the data would visit.
MAX_YAML_VALUES = 100_000


class _StrictLoader(yaml.SafeLoader):
    """``yaml.safe_load``'s loader, refusing a key given twice in one mapping (YAML forbids
    it; PyYAML keeps the last silently, and a section written twice loses its first half)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # "<<: *base": the keys given beside it override the merged ones
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node)
            except TypeError:
                continue  # an unhashable key: the constructor names it
            if first is not key_node:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found the key {short_repr(key)} a second time (first at line "
                    f"{first.start_mark.line + 1})",
                    key_node.start_mark,
                )
        return super().construct_mapping(node, deep=deep)


def _count_values(data: Any, limit: int) -> bool:
    """Whether ``data`` holds at most ``limit`` values, each alias counted as often as it is
    used (a self-referring list never ends: more than any limit)."""
    stack, count = [data], 0
    while stack:
        value = stack.pop()
        count += 1
        if count > limit:
            return False
        if isinstance(value, dict):
            stack.extend(value.keys())
            stack.extend(value.values())
        elif isinstance(value, list | tuple | set):
            stack.extend(value)
    return True


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping from a UTF-8 file.

    A repo-relative path in a shipped folder (``envs/gappy_stand.yaml``) that the working
    directory lacks is read from the installed copy (:func:`cropnav_gym.shipped.resolve`).

    Raises:
        ConfigFileNotFoundError: the file does not exist.
        ConfigError: naming the file, when the path is empty or a directory, the file cannot
            be read, is larger than :data:`MAX_YAML_BYTES`, is not UTF-8 text, is not valid
            YAML (a key given twice in one mapping included), nests too deeply, holds more than
            :data:`MAX_YAML_VALUES` values once its aliases are expanded or does not hold a
            mapping.
    """
    if not str(path):
        raise ConfigError("config file: the path is empty")
    try:
        path = shipped.resolve(path)
        folder, missing = path.is_dir(), not path.exists()
    except (OSError, ValueError) as err:  # a path too long, or holding a NUL character
        raise ConfigError(f"config file {short_repr(str(path))}: unusable path: {err}") from None
    if folder:
        raise ConfigError(f"{path}: is a directory, not a YAML file")
    if missing:
        raise ConfigFileNotFoundError(f"config file not found: {path}")
    try:
        text = read_user_text(path, MAX_YAML_BYTES)
    except UnreadableFileError as err:
        raise ConfigError(f"{path}: {err}") from None
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid YAML: nested too deeply") from None
    if not _count_values(data, MAX_YAML_VALUES):
        raise ConfigError(
            f"{path}: holds more than {MAX_YAML_VALUES:,} values once its aliases are "
            "expanded (an alias repeating itself?)"
        )
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping, got {type(data).__name__}")
    return data
