"""Hypothesis strategies drawn from a pydantic schema, for the fuzzed contract (issue 26).

:func:`leaves` walks a model (the parameter model of a study kind, the setup schema) into its
settable keys, each with its annotation and constraints; :func:`values` draws values for one key
from them: inside, at and across the bounds, huge and tiny numbers, NaN and infinities, swapped and
empty lists, unit strings of the right and of a wrong dimension, and wrong types.
:func:`near_values` draws only values that keep a run cheap (sizes and times within a factor two
of the shipped ones). :func:`set_item` writes a value as the ``--set KEY=VALUE`` text the CLI
parses (YAML).
"""

from __future__ import annotations

import math
import re
import types
import typing
from dataclasses import dataclass
from typing import Any

import annotated_types as at
import yaml
from hypothesis import strategies as st
from pydantic import BaseModel

from saddlectl.config.schema import SIUnit

#: numbers every numeric key is tried with
SPECIAL_NUMBERS = (0.0, -0.0, -1.0, 1.0, 5e-324, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf,
                   math.nan)
#: values of a wrong type for any key
WRONG_TYPES = ("banana", "", [1.0], {"a": 1}, [[1.0]])
#: a unit of a wrong dimension for any unit-bearing key (and for a dimensionless one)
WRONG_UNIT = "3 s"


@dataclass(frozen=True)
class Leaf:
    """One settable key of a schema.

    Attributes
    ----------
    key : str
        Dotted key relative to the model (``objective.perp_weight``, ``cases.0.omega_ratio``).
    annotation : Any
        The field's annotation with ``Annotated`` and ``Optional`` taken off.
    constraints : tuple
        The ``annotated_types`` bounds and the :class:`~saddlectl.config.schema.SIUnit` of the field.
    optional : bool
        None is a valid value.
    default : Any
        The value in the base data (or the field default), None if neither.
    """

    key: str
    annotation: Any
    constraints: tuple
    optional: bool
    default: Any


def _unwrap(annotation: Any, metadata: tuple = ()) -> tuple[Any, tuple, bool]:
    """(bare annotation, constraints, optional) of a field annotation."""
    optional = False
    constraints = [m for m in metadata if isinstance(m, at.BaseMetadata | SIUnit)]
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            annotation, *extra = typing.get_args(annotation)
            for item in extra:
                constraints += [m for m in getattr(item, "metadata", [item])
                                if isinstance(m, at.BaseMetadata | SIUnit)]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            optional = optional or len(args) < len(typing.get_args(annotation))
            if len(args) != 1:
                return annotation, tuple(constraints), optional
            annotation = args[0]
        else:
            return annotation, tuple(constraints), optional


def _model_of(annotation: Any) -> type[BaseModel] | None:
    return annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None


def _item_model(annotation: Any) -> type[BaseModel] | None:
    """The model of a list or tuple of models (``beam.modes``), None otherwise."""
    if typing.get_origin(annotation) in (list, tuple):
        args = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        if len(args) == 1:
            return _model_of(_unwrap(args[0])[0])
    return None


def leaves(model: type[BaseModel], base: Any = None, prefix: str = "") -> list[Leaf]:
    """Every settable key of ``model``, nested models walked (lists of models by index of ``base``).

    Parameters
    ----------
    model : type of pydantic.BaseModel
        The schema.
    base : dict, optional
        Data of a valid instance (the shipped file): defaults of the keys, and the items of lists
        of models to walk.
    prefix : str
        Prepended to every key.
    """
    base = base if isinstance(base, dict) else {}
    result = []
    for name, info in model.model_fields.items():
        annotation, constraints, optional = _unwrap(info.annotation, tuple(info.metadata))
        default = base.get(name, None if info.is_required() else info.default)
        if isinstance(default, BaseModel):
            default = default.model_dump()
        nested, items = _model_of(annotation), _item_model(annotation)
        if nested is not None:
            result += leaves(nested, default, f"{prefix}{name}.")
            if optional:
                result.append(Leaf(f"{prefix}{name}", type(None), (), True, None))
        elif items is not None and isinstance(default, list | tuple) and default:
            for index, item in enumerate(default):
                result += leaves(items, item, f"{prefix}{name}.{index}.")
        else:
            result.append(Leaf(f"{prefix}{name}", annotation, constraints, optional, default))
    return result


def _bounds(constraints: tuple) -> tuple[float | None, float | None]:
    lower = upper = None
    for c in constraints:
        if isinstance(c, at.Gt | at.Ge):
            lower = float(getattr(c, "gt", getattr(c, "ge", None)))
        elif isinstance(c, at.Lt | at.Le):
            upper = float(getattr(c, "lt", getattr(c, "le", None)))
    return lower, upper


def _unit(constraints: tuple) -> str | None:
    return next((str(c) for c in constraints if isinstance(c, SIUnit)), None)


def _boundary_floats(lower: float | None, upper: float | None) -> list[float]:
    """The bounds and their next floats on either side, and values just across them."""
    out = []
    for bound in (b for b in (lower, upper) if b is not None):
        out += [bound, math.nextafter(bound, math.inf), math.nextafter(bound, -math.inf),
                bound * (1 + 1e-9) if bound else 1e-9, bound * (1 - 1e-9) if bound else -1e-9]
    return out


def _floats(leaf: Leaf) -> st.SearchStrategy:
    lower, upper = _bounds(leaf.constraints)
    default = leaf.default if isinstance(leaf.default, int | float) and not isinstance(leaf.default, bool) \
        else None
    numbers = st.one_of(
        st.sampled_from(_boundary_floats(lower, upper) + list(SPECIAL_NUMBERS)),
        st.floats(min_value=lower, max_value=upper, allow_nan=False) if lower is not None or upper is not None
        else st.floats(allow_nan=False, allow_infinity=False),
        st.floats(allow_nan=True, allow_infinity=True),
        *([st.builds(lambda k, d=default: d * 10.0 ** k, st.integers(-6, 6))] if default else []),
    )
    unit = _unit(leaf.constraints)
    if unit is None:
        return numbers
    text = unit if unit != "1" else ""
    return st.one_of(numbers, st.builds(lambda v: f"{v:g} {text}".strip(), numbers), st.just(WRONG_UNIT))


def _ints(leaf: Leaf) -> st.SearchStrategy:
    lower, upper = _bounds(leaf.constraints)
    default = leaf.default if isinstance(leaf.default, int) and not isinstance(leaf.default, bool) else 1
    edges = [int(b) + d for b in (lower, upper) if b is not None for d in (-1, 0, 1)]
    return st.one_of(st.sampled_from([*edges, 0, -1, 2**31, 2**63, 10**30, default * 2, default // 2]),
                     st.integers(), st.sampled_from([2.5, 1e300, math.nan, math.inf, True]))


def _literals(leaf: Leaf) -> st.SearchStrategy:
    choices = list(typing.get_args(leaf.annotation))
    return st.one_of(st.sampled_from(choices), st.sampled_from(["banana", 1, [choices[0]]]))


def _strings(leaf: Leaf) -> st.SearchStrategy:
    pattern = next((getattr(c, "pattern", None) for c in leaf.constraints if getattr(c, "pattern", None)),
                   None)
    good = st.from_regex(pattern, fullmatch=True) if pattern else st.text(max_size=8)
    return st.one_of(good, st.sampled_from(["banana", "", "xy", 3]))


def _sequences(leaf: Leaf) -> st.SearchStrategy:
    args = [a for a in typing.get_args(leaf.annotation) if a is not Ellipsis]
    item_annotation, item_constraints, item_optional = _unwrap(args[0]) if args else (Any, (), False)
    shipped = list(leaf.default) if isinstance(leaf.default, list | tuple) else []
    item = values(Leaf(f"{leaf.key}.item", item_annotation, item_constraints, item_optional,
                       shipped[0] if shipped else None))
    mutated = st.builds(lambda i, v: [*shipped[:i], v, *shipped[i + 1:]],
                        st.integers(0, max(len(shipped) - 1, 0)), item) if shipped else st.nothing()
    return st.one_of(
        st.just([]), st.lists(item, min_size=1, max_size=4), mutated,
        st.just(shipped[::-1]), st.just(shipped[:1]), st.just(shipped * 2), item,
    )


def values(leaf: Leaf) -> st.SearchStrategy:
    """Values for one key: valid ones, boundary values, huge and tiny numbers, wrong types."""
    annotation = leaf.annotation
    origin = typing.get_origin(annotation)
    if annotation is type(None):
        own = st.just(None)
    elif annotation is bool:
        own = st.sampled_from([True, False, 2, 0.5])
    elif annotation is int:
        own = _ints(leaf)
    elif annotation is float:
        own = _floats(leaf)
    elif origin is typing.Literal:
        own = _literals(leaf)
    elif annotation is str:
        own = _strings(leaf)
    elif origin in (list, tuple):
        own = _sequences(leaf)
    elif origin in (typing.Union, types.UnionType):
        own = st.one_of([values(Leaf(leaf.key, *_unwrap(a), leaf.default))
                         for a in typing.get_args(annotation)])
    else:
        own = st.nothing()
    extra = [st.sampled_from(WRONG_TYPES)]
    if leaf.optional:
        extra.append(st.none())
    return st.one_of(own, *extra)


#: keys whose value sets the cost of a run: a count, a time, a rate, a frequency or an iteration limit
COST_KEY = re.compile(r"(^|\.)(n_|max_)|_s$|rate_hz$|frequency_hz$|save_every|horizon|intervals|"
                      r"grid_points|samples_per|directions|bands_per|multiple|_ratios$|cases|levels|_m$")


def near_values(leaf: Leaf) -> st.SearchStrategy:
    """Values that keep a run as cheap as the shipped one: a cost key (:data:`COST_KEY`) within a
    factor two of its shipped value or at a lower bound; any other number across its whole range
    (huge and tiny included); lists shortened or reversed; choices among the valid ones."""
    default, annotation = leaf.default, leaf.annotation
    lower, _ = _bounds(leaf.constraints)
    if isinstance(default, bool) or annotation is bool:
        return st.sampled_from([True, False])
    if typing.get_origin(annotation) is typing.Literal:
        return st.sampled_from(list(typing.get_args(annotation)))
    if isinstance(default, list | tuple):
        return st.sampled_from([list(default), list(default)[::-1], list(default)[:1], list(default)[-1:]])
    if not isinstance(default, int | float):
        return st.just(default)
    cheap = COST_KEY.search(leaf.key) is not None
    if isinstance(default, int) and annotation is int:
        low = int(lower) if lower is not None else 0
        return st.integers(max(low, default // 2), max(low, default * 2)) if cheap else \
            st.one_of(st.integers(low, low + 3), st.sampled_from([default, 10**6]))
    scaled = st.floats(0.5, 2.0).map(lambda f, d=default: d * f)
    if cheap:  # halved or doubled (a whole number of steps per sample stays one), or at a bound of 0
        return st.sampled_from([default * 0.5, default * 2.0, *([0.0] if lower == 0 else [])])
    return st.one_of(scaled, _floats(leaf).filter(lambda v: isinstance(v, float) and math.isfinite(v)))


def yaml_text(value: Any) -> str:
    """``value`` as the YAML text ``--set`` parses back to it (``.nan``, flow-style lists)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf).strip()
    return text.removesuffix("...").strip()


def set_item(key: str, value: Any) -> str:
    """The ``--set KEY=VALUE`` argument that sets ``key`` to ``value``."""
    return f"{key}={yaml_text(value)}"


# --- what a refusal must look like (the fuzzed CLI contract) ---
def key_names(change: dict) -> set[str]:
    """What a refusal of ``change`` may name: a changed key or its field name."""
    names = set()
    for key in change:
        parts = key.removeprefix("params.").split(".")
        names |= {key, *(p for p in parts if not p.isdigit())}
    return names


def assert_one_line(err: str, prefix: str) -> str:
    """The one ``saddlectl: <prefix>`` line of ``err`` (other lines: one-line warnings only)."""
    lines = err.strip().splitlines()
    assert lines and all(line.startswith("saddlectl: ") for line in lines), err
    hits = [line for line in lines if line.startswith(f"saddlectl: {prefix}")]
    assert len(hits) == 1, err
    return hits[0]


def assert_names_a_key(line: str, change: dict) -> None:
    named = {name for name in key_names(change) if re.search(rf"(?<![\w]){re.escape(name)}(?![\w])", line)}
    assert named, f"{line!r} names none of {sorted(change)}"
