"""Flags made from a settings model's Fields: the model is the one declaration.

`section_flags(group, GPSettings)` adds `--max-depth` for `GPSettings.max_depth`, with
the Field's description as its help, its bounds as the flag's type and its default in
the help, and returns {flag's dest: field} for `spec_sections` to read back. A field
added to a model is a flag at once; the command decides only what the model cannot
say: another flag name where two sections share a field name (`rename`), a parser for
a value that is not typed on the command line as it is stored (`parsers`: `--initial`
reads a file), a help text of its own (`helps`), and fields it leaves out (`skip`).
Fields of other models (nested settings) are left to the command's JSON files.
"""

from __future__ import annotations

import argparse
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal

import annotated_types
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from islandgp.cli.options import add, choice, count, number, parse_bool


def _bounds(info: FieldInfo) -> tuple[float | None, float | None, bool, bool]:
    """(low, high, low is exclusive, high is exclusive) from the Field's constraints."""
    low: Any = None
    high: Any = None
    low_open = high_open = False
    for m in info.metadata:
        if isinstance(m, annotated_types.Ge):
            low = m.ge
        elif isinstance(m, annotated_types.Gt):
            low, low_open = m.gt, True
        elif isinstance(m, annotated_types.Le):
            high = m.le
        elif isinstance(m, annotated_types.Lt):
            high, high_open = m.lt, True
    return low, high, low_open, high_open


def _scalar(annotation: Any) -> Any:
    """The annotation without `None` (an optional int is an int on the command line)."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0]
        if str in args:  # rooms: a spec string, or a list of them (a string here)
            return str
    return annotation


def int_pair(text: str) -> tuple[int, int]:
    """LOW,HIGH (or one number for both)."""
    low, _, high = text.partition(",")
    try:
        return int(low), int(high or low)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be LOW,HIGH, got {text!r}") from None


def parser_for(info: FieldInfo) -> tuple[Callable[[str], Any], str | None] | None:
    """The flag's type and metavar for a field, or None when it is not typed on a
    command line (a nested model, a tuple of strings)."""
    kind = _scalar(info.annotation)
    low, high, low_open, high_open = _bounds(info)
    if kind is bool:
        return parse_bool, "true|false"
    if kind is int:
        lo = None if low is None else int(low) + (1 if low_open else 0)
        hi = None if high is None else int(high) - (1 if high_open else 0)
        return count(lo, hi), None
    if kind is float:
        return number(low, high, low_open=low_open, high_open=high_open), None
    if kind is str:
        return str, None
    if typing.get_origin(kind) is Literal:
        names = [str(a) for a in typing.get_args(kind)]
        return choice(*names), "|".join(names)
    if kind == tuple[int, int]:
        return int_pair, "LOW,HIGH"
    return None


def shown_default(info: FieldInfo) -> str | None:
    if info.default_factory is not None or info.default is PydanticUndefined:
        return None
    value = info.default
    if value is None or value == ():
        return None
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value)
    return str(value)


def flag_fields(
    model: type[BaseModel],
    rename: Mapping[str, str] | None = None,
    parsers: Mapping[str, Callable[[str], Any]] | None = None,
    skip: tuple[str, ...] = (),
) -> dict[str, str]:
    """{flag's dest: field} for every field of `model` that is a flag."""
    rename, parsers = rename or {}, parsers or {}
    return {
        rename.get(name, name): name
        for name, info in model.model_fields.items()
        if name not in skip and (name in parsers or parser_for(info) is not None)
    }


def section_flags(
    group: argparse.ArgumentParser | argparse._ArgumentGroup,
    model: type[BaseModel],
    *,
    rename: Mapping[str, str] | None = None,
    parsers: Mapping[str, Callable[[str], Any]] | None = None,
    metavars: Mapping[str, str] | None = None,
    helps: Mapping[str, str] | None = None,
    skip: tuple[str, ...] = (),
) -> dict[str, str]:
    """Add a flag for each field of `model` (see the module docstring); {dest: field}."""
    rename, parsers = rename or {}, parsers or {}
    metavars, helps = metavars or {}, helps or {}
    fields = flag_fields(model, rename, parsers, skip)
    for dest, name in fields.items():
        info = model.model_fields[name]
        if name in parsers:
            kind, metavar = parsers[name], None
        else:
            found = parser_for(info)
            assert found is not None
            kind, metavar = found
        text = helps.get(name) or info.description or name.replace("_", " ")
        default = shown_default(info)
        if default is not None and "(default" not in text:
            text = f"{text} (default {default})"
        extra: dict[str, Any] = {"dest": dest}
        metavar = metavars.get(name, metavar)
        if metavar:
            extra["metavar"] = metavar
        add(group, "--" + dest.replace("_", "-"), type=kind, help=text, **extra)
    return fields


def spec_sections(args: argparse.Namespace, sections: Mapping[str, Mapping[str, str]]) -> dict:
    """{section: {field: value}} of the flags given, for the job spec."""
    out: dict[str, dict] = {}
    for section, fields in sections.items():
        for dest, name in fields.items():
            value = getattr(args, dest, None)
            if value is not None:
                out.setdefault(section, {})[name] = (
                    list(value) if isinstance(value, tuple) else value
                )
    return out
