"""Flags: typed, documented, and each readable from an `ISLANDGP_<FLAG>` variable.

`add(parser, "--population", type=count(2), default=1000, help=...)` declares a flag
whose default also comes from `ISLANDGP_POPULATION`, parsed with the flag's own type: a
bad value there is one line naming the variable (exit 2), never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from islandgp.common.errors import SettingsError

ENV_PREFIX = "ISLANDGP_"


def env_name(flag: str) -> str:
    return ENV_PREFIX + flag.lstrip("-").upper().replace("-", "_")


def _parse_bool(text: str) -> bool:
    value = text.strip().lower()
    if value in ("1", "true", "yes", "on"):
        return True
    if value in ("0", "false", "no", "off", ""):
        return False
    raise argparse.ArgumentTypeError("expected 1/0, true/false, yes/no or on/off")


def add(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    *flags: str,
    help: str,
    type: Callable[[str], Any] | None = None,
    default: Any = None,
    env: bool = True,
    **kw: Any,
) -> None:
    """A flag with help text and (unless `env=False`) an ISLANDGP_* default."""
    if not help:
        raise ValueError(f"flag {flags[0]} needs help text")
    name = env_name(flags[0])
    raw = os.environ.get(name) if env else None
    suffix = f" (env {name})" if env else ""
    action = kw.get("action")
    if action == "store_true":
        if raw is not None:
            default = _env_value(name, raw, _parse_bool)
        parser.add_argument(*flags, default=bool(default), help=help + suffix, **kw)
        return
    if action == "append":
        if raw is not None:
            default = [x.strip() for x in raw.split(",") if x.strip()]
        if type is not None:
            kw["type"] = type
        parser.add_argument(*flags, default=default, help=help + suffix, **kw)
        return
    if raw is not None:
        default = _env_value(name, raw, type or str)
    if type is not None:
        kw["type"] = type
    parser.add_argument(*flags, default=default, help=help + suffix, **kw)


def _env_value(name: str, raw: str, parse: Callable[[str], Any]) -> Any:
    try:
        return parse(raw)
    except (argparse.ArgumentTypeError, ValueError) as exc:
        raise SettingsError(f"{name}={raw!r}: {exc}") from None


# --- types --------------------------------------------------------------------------------


def count(minimum: int = 0, maximum: int | None = None) -> Callable[[str], int]:
    """An integer in [minimum, maximum]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum or (maximum is not None and value > maximum):
            bound = f"{minimum}..{maximum}" if maximum is not None else f">= {minimum}"
            raise argparse.ArgumentTypeError(f"{value} is out of range (must be {bound})")
        return value

    parse.__name__ = "integer"
    return parse


def number(minimum: float | None = None, maximum: float | None = None) -> Callable[[str], float]:
    """A finite float in [minimum, maximum]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if value != value or value in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"{value} is out of range ({minimum}..{maximum})")
        return value

    parse.__name__ = "number"
    return parse


def depth_range(text: str) -> tuple[int, int]:
    """LOW,HIGH (or one depth for both)."""
    low, _, high = text.partition(",")
    try:
        pair = (int(low), int(high or low))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be LOW,HIGH, got {text!r}") from None
    return pair


def choice(*names: str) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"{text!r} is not one of {', '.join(names)}")
        return text

    parse.__name__ = "choice"
    return parse


def read_program_lines(path: str) -> list[tuple[int, str]]:
    """The program lines of a text file ('-': standard input) with their 1-based line
    numbers; blank lines and # comments are skipped. SettingsError names a fault."""
    try:
        if path == "-":
            lines = sys.stdin.read().splitlines()
        else:
            lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise SettingsError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SettingsError(f"{path}: not a text file of programs") from None
    return [
        (n, line)
        for n, line in enumerate(lines, 1)
        if line.strip() and not line.lstrip().startswith("#")
    ]


def programs_file(path: str) -> list[str]:
    """An argparse type: the programs of a text file, one per line, stripped."""
    try:
        texts = [line.strip() for _, line in read_program_lines(path)]
    except SettingsError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not texts:
        raise argparse.ArgumentTypeError(f"{path}: holds no program")
    return texts


def read_json_file(path: str, what: str) -> dict:
    """A JSON object from a file, or one line naming the fault."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise SettingsError(f"{path}: cannot read: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SettingsError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise SettingsError(f"{path}: {what} must be a JSON object")
    return data
