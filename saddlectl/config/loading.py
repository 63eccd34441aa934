"""Reading YAML, applying ``KEY=VALUE`` overrides and turning validation errors into one-line messages."""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from saddlectl.config.schema import Setup
from saddlectl.errors import ConfigError

M = TypeVar("M", bound=BaseModel)


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping from ``path``.

    Raises
    ------
    ConfigError
        If the file is missing, is not valid YAML or is not a mapping.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read file ({exc.strerror})") from None
    return parse_yaml(text, str(path))


def parse_yaml(text: str, source: str = "<string>") -> dict[str, Any]:
    """Parse YAML text that must hold a mapping; ``source`` names it in errors."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{source}:{where}: invalid YAML ({problem})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of keys to values, got {type(data).__name__}")
    return data


def parse_set_arguments(items: Iterable[str]) -> dict[str, Any]:
    """Turn CLI ``--set KEY=VALUE`` strings into a mapping; values are parsed as YAML scalars.

    ``particle.radius="100 nm"`` gives ``{"particle.radius": "100 nm"}``; ``seed=3`` gives an int.
    """
    result: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. particle.radius='100 nm'")
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            value = raw
        result[key] = value
    return result


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any] | None,
                    source: str = "override") -> dict[str, Any]:
    """Return a deep copy of ``data`` with dotted-key ``overrides`` applied.

    List items are addressed by index (``beam.modes.1.amplitude``). A key that does not exist is
    created (the schema then rejects it if it is unknown).
    """
    result = copy.deepcopy(dict(data))
    for dotted, value in (overrides or {}).items():
        parts = dotted.split(".")
        node: Any = result
        for depth, part in enumerate(parts[:-1]):
            here = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                node = node[_list_index(part, node, here, source)]
            elif isinstance(node, dict):
                if not isinstance(node.get(part), dict | list):
                    node[part] = {}
                node = node[part]
            else:
                raise ConfigError(f"{source} {dotted}: {'.'.join(parts[:depth])} is a value, "
                                  f"not a section")
        last = parts[-1]
        if isinstance(node, list):
            node[_list_index(last, node, dotted, source)] = value
        else:
            node[last] = value
    return result


def _list_index(part: str, node: list, key: str, source: str) -> int:
    try:
        index = int(part)
        node[index]
    except (ValueError, IndexError):
        raise ConfigError(f"{source} {key}: expected an index 0..{len(node) - 1}, "
                          f"got {part!r}") from None
    return index


def validate(model: type[M], data: Mapping[str, Any], prefix: str = "") -> M:
    """Validate ``data`` against a pydantic ``model``; errors become a one-line :class:`ConfigError`.

    Parameters
    ----------
    model : type of pydantic.BaseModel
        Schema to validate against (unknown keys are rejected).
    data : mapping
        Raw data (from YAML plus overrides).
    prefix : str
        Prepended to key paths in messages (e.g. ``"params."``).
    """
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(describe_validation_error(exc, model, prefix)) from None


def describe_validation_error(exc: ValidationError, model: type[BaseModel], prefix: str = "") -> str:
    """One line naming the key path, the value found and what was expected (first error only)."""
    errors = exc.errors(include_url=False)
    err = errors[0]
    loc = [str(p) for p in err["loc"] if not _is_union_tag(p)]
    key = prefix + ".".join(loc) if loc else (prefix.rstrip(".") or model.__name__)
    value = err.get("input")
    kind = err["type"]
    ctx = err.get("ctx") or {}
    if kind == "extra_forbidden":
        allowed = _allowed_keys(model, loc[:-1])
        hint = f"; allowed keys here: {', '.join(allowed)}" if allowed else ""
        text = f"{key}: unknown key{hint}"
    elif kind == "missing":
        text = f"{key}: required key is missing"
    elif kind == "value_error":
        message = str(ctx.get("error", err["msg"]))
        if message.startswith(f"{key}:"):
            text = message
        elif isinstance(value, dict):
            text = f"{key}: {message}" if loc else f"{message}"
        else:
            text = f"{key}: {message}"
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        symbol = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
                  "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()))
        shown = f"{value:.6g}" if isinstance(value, float) else repr(value)
        text = f"{key}: got {shown} (SI), expected a value {symbol} {bound}"
    elif kind == "literal_error":
        text = f"{key}: got {value!r}, expected one of {ctx.get('expected')}"
    else:
        text = f"{key}: got {value!r}, {err['msg'][0].lower()}{err['msg'][1:]}"
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return text


def _is_union_tag(part: Any) -> bool:
    return isinstance(part, str) and part in {"float", "tuple[float, float]", "int", "str"}


def _allowed_keys(model: type[BaseModel], loc: list[str]) -> list[str]:
    current: Any = model
    for part in loc:
        if part.isdigit():
            continue
        field = getattr(current, "model_fields", {}).get(part)
        if field is None:
            return []
        current = _model_of(field.annotation)
        if current is None:
            return []
    return sorted(getattr(current, "model_fields", {}))


def _model_of(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _model_of(arg)
        if found is not None:
            return found
    return None


def load_setup(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Setup:
    """Read a setup YAML file, apply dotted-key overrides and validate it.

    Raises
    ------
    ConfigError
        With one line naming the file, the key path, the value and what was expected.
    """
    data = read_yaml(path)
    data = apply_overrides(data, overrides)
    try:
        return validate(Setup, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
