"""How a run's :class:`~sagin.config.run.Config` is resolved: strict conversion from nested
mappings (:func:`from_dict`, :func:`to_dict`), the YAML reader, ``key=value`` overrides, the
embedded profiles (:data:`PROFILES`) and :func:`load_config`."""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar, Union, get_args, get_origin

import yaml

from sagin.config.memory import check_memory
from sagin.config.run import Config
from sagin.config.validation import ConfigError

T = TypeVar("T")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str) -> Any:
    """Check ``value`` against the type hint ``tp`` and convert lists to tuples."""
    origin = get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):  # a hint: a class, not an instance
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {type(value).__name__}")
        return _build(tp, value, key)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{key}: {'; '.join(errors)}")
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: must be one of {list(allowed)}, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in pairs)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected a bool, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an int, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported field type {_type_name(tp)}")  # pragma: no cover


def _build(cls: type[T], data: dict[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            f"{where}{unknown[0]}: unknown key (valid keys: {', '.join(sorted(names))})"
        )
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _convert(hints[name], value, key)
    return cls(**kwargs)


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Build the dataclass ``cls`` from a nested mapping, checking keys, types and values.

    Missing keys take their defaults. Raises :class:`ConfigError` naming the dotted key.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"top level: expected a mapping, got {type(data).__name__}")
    return _build(cls, data, "")


def to_dict(obj: Any) -> Any:
    """The nested plain-Python form (lists, not tuples) of a config, ready for YAML."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj


def differing_keys(a: Any, b: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted key, value in a, value in b)`` wherever two nested mappings (:func:`to_dict`
    of two configurations) differ, in sorted key order; a key one of them lacks is None there.
    """
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += differing_keys(a.get(key), b.get(key), f"{prefix}.{key}" if prefix else key)
        return out
    return [] if a == b else [(prefix, a, b)]


def _deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` strings (values parsed as YAML) to a nested mapping."""
    out = dict(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"override {item!r}: empty key")
        try:
            value = _safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{key}: cannot parse value {raw!r}: {_yaml_problem(exc)}") from None
        nested: Any = value
        for part in reversed(key.split(".")):
            nested = {part: nested}
        out = _deep_merge(out, nested)
    return out


DERIVED_PROFILES: dict[str, tuple[str, tuple[str, ...]]] = {
    "swarm20-L10": ("swarm20", ("scenario.channel.num_paths=10",)),
}
"""Named points of an embedded profile, ``name: (profile, overrides)``: the profile with these
``key=value`` overrides applied before any ``--config`` or ``--set``. ``swarm20-L10`` is the
channel study's rich-multipath point (L = 10 paths, K = 10 dB, D = 4 lambda; docs/MODEL.md
"paths"), where the mechanism rows of docs/RESULTS.md were measured beside the default L = 3;
the paper's own L = 3 stays the default."""

PROFILES = ("paper", "quick", "swarm20", *DERIVED_PROFILES)
"""The configuration profiles: embedded (``sagin/configs/<name>.yaml``), then derived
(:data:`DERIVED_PROFILES`)."""


def split_profile(name: str) -> tuple[str, tuple[str, ...]]:
    """``(embedded profile, overrides)`` of a profile name: a derived profile's base and its
    overrides, an embedded one with none."""
    return DERIVED_PROFILES.get(name, (name, ()))


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``6.7e9`` (YAML 1.2 floats) as a float, not a string; keeps
    timestamps as strings (``epoch_utc: 2026-03-20T04:00:00`` is the documented form, not a
    ``datetime``); and refuses a key given twice in one mapping (YAML's last-wins would drop
    the first value silently)."""

    # The ignore: types-PyYAML declares this class attribute of PyYAML's as an instance one.
    yaml_implicit_resolvers: ClassVar[dict[Any, list[Any]]] = {  # type: ignore[misc]
        first: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:timestamp"]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)"
        r"|[-+]?(?:[0-9][0-9_]*)\.[0-9_]*"
        r"|[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
    ),
    list("-+0123456789."),
)


def _safe_load(text: str) -> Any:
    return yaml.load(text, Loader=_Loader)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: its problem and where (line, column)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        m = exc.problem_mark
        return f"{exc.problem} (line {m.line + 1}, column {m.column + 1})"
    return " ".join(str(exc).split())


def _read_yaml(text: str, source: str) -> dict[str, Any]:
    try:
        data = _safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {_yaml_problem(exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping")
    return data


def load_config_file(path: str | Path) -> Config:
    """A resolved configuration saved as YAML (a run's ``config.yaml``), with no profile under
    it: keys added to the project since it was written take their defaults.

    :raises ConfigError: naming the file and what is wrong with it (missing, not UTF-8, not
        YAML, not a mapping, or the key that is invalid).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    data = _read_yaml(text, str(path))
    try:
        return from_dict(Config, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def profile_dict(name: str) -> dict[str, Any]:
    """The nested mapping of a profile (one of :data:`PROFILES`; a derived one with its
    overrides applied)."""
    if name not in PROFILES:
        raise ConfigError(f"profile: unknown profile {name!r} (choose from {list(PROFILES)})")
    base, overrides = split_profile(name)
    text = resources.files("sagin.configs").joinpath(f"{base}.yaml").read_text()
    return apply_overrides(_read_yaml(text, f"profile {base}"), list(overrides))


def load_config(
    profile: str = "paper",
    config_file: str | Path | None = None,
    overrides: list[str] | None = None,
) -> Config:
    """Resolve a run's configuration: embedded profile, then a YAML file, then ``key=value``s.

    :param profile: a profile, one of :data:`PROFILES` (embedded or derived).
    :param config_file: optional YAML file whose keys override the profile's.
    :param overrides: optional ``dotted.key=value`` strings applied last.
    """
    data = profile_dict(profile)
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"config file {str(path)!r}: no such file")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"config file {str(path)!r}: not UTF-8 text ({exc.reason})") from None
        data = _deep_merge(data, _read_yaml(text, str(path)))
    if overrides:
        data = apply_overrides(data, overrides)
    cfg = from_dict(Config, data)
    check_memory(cfg)
    return cfg
