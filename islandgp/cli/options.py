"""Flags: typed, documented, and each readable from the variable of its own command.

`add(parser, "--population", type=count(2), default=1000, help=...)` on the `evolve`
parser declares a flag whose default also comes from `ISLANDGP_EVOLVE_POPULATION`: a
variable is read only by the command whose flag it sets (`ISLANDGP_<COMMAND>_<FLAG>`,
`ISLANDGP_ROOMS_IMPORT_START` for an action of `rooms`), and only once that command
runs, so a bad value never breaks another command (`islandgp --version` included).
A flag that is one concept wherever it appears (the coordinator's URL and token, the
Zenoh connection, slots and threads) declares its scope with `env=SHARED`: it reads
`ISLANDGP_<FLAG>` in every command that has it. A value is parsed with the flag's own
type; a bad one is one line naming the variable and the command (exit 2).

`scope_env(parser)` names each command's variables once the parsers are built, and
`resolve_env(parser, args)` fills the flags left unset after parsing.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from islandgp.common.errors import SettingsError

ENV_PREFIX = "ISLANDGP_"
SHARED = "shared"  # env=SHARED: ISLANDGP_<FLAG>, one concept in every command that has it


class _Unset:
    """The parsed value of a flag not given on the command line (resolved after parsing)."""

    def __repr__(self) -> str:
        return "<unset>"


UNSET: Any = _Unset()


@dataclass
class EnvFlag:
    """How a flag reads its variable: the name (set by scope_env unless shared), the parse
    of one value, the default without the variable, and the flag's kind."""

    flag: str
    parse: Callable[[str], Any]
    default: Any
    kind: str  # "switch", "list" or "value"
    name: str | None = None
    item_type: Callable[[str], Any] | None = None
    choices: Any = None


def env_name(flag: str, command: tuple[str, ...] = ()) -> str:
    parts = [*command, flag.lstrip("-")]
    return ENV_PREFIX + "_".join(parts).upper().replace("-", "_")


def parse_bool(text: str) -> bool:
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
    env: bool | str = True,
    **kw: Any,
) -> argparse.Action:
    """A flag with help text and (unless `env=False`) a variable: the command's own
    (`env=True`) or `ISLANDGP_<FLAG>` in every command (`env=SHARED`)."""
    if not help:
        raise ValueError(f"flag {flags[0]} needs help text")
    help = help.replace("%(default)s", str(default))
    if kw.get("required"):
        env = False  # a required flag is given on the command line
    action_kind = kw.get("action")
    if type is not None:
        kw["type"] = type
    if not env:
        if action_kind == "store_true":
            default = bool(default)
        return parser.add_argument(*flags, default=default, help=help, **kw)
    if action_kind == "store_true":
        marker = EnvFlag(flags[0], parse_bool, bool(default), "switch")
        action = parser.add_argument(*flags, default=UNSET, help=help, **kw)
    elif action_kind == "append":  # argparse appends to the default: None stands for unset
        marker = EnvFlag(flags[0], str, default, "list", item_type=type)
        action = parser.add_argument(*flags, default=None, help=help, **kw)
    else:
        if isinstance(default, str) and type is not None:
            default = type(default)
        marker = EnvFlag(flags[0], type or str, default, "value")
        action = parser.add_argument(*flags, default=UNSET, help=help, **kw)
    marker.choices = kw.get("choices")
    if env == SHARED:
        marker.name = env_name(flags[0])
        action.help = f"{help} (env {marker.name})"
    action.islandgp_env = marker  # type: ignore[attr-defined]
    return action


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def scope_env(parser: argparse.ArgumentParser, command: tuple[str, ...] = ()) -> None:
    """Name the variable of every command's own flags, ISLANDGP_<COMMAND>_<FLAG>."""
    for action in parser._actions:
        marker = getattr(action, "islandgp_env", None)
        if marker is not None and marker.name is None:
            marker.name = env_name(marker.flag, command)
            action.help = f"{action.help} (env {marker.name})"
    sub = _subparsers(parser)
    if sub is not None:
        seen: set[int] = set()
        for name, child in sub.choices.items():
            if id(child) not in seen:  # an alias maps to the same parser
                seen.add(id(child))
                scope_env(child, (*command, name))


def resolve_env(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Fill every flag of the command that runs that was not given: from its variable
    when set (SettingsError naming the variable and the command when it does not
    parse), else its default."""
    chain, command = [parser], []
    sub = _subparsers(parser)
    while sub is not None and getattr(args, sub.dest, None) in sub.choices:
        name = getattr(args, sub.dest)
        command.append(name)
        chain.append(sub.choices[name])
        sub = _subparsers(chain[-1])
    where = " ".join(["islandgp", *command])
    for p in chain:
        for action in p._actions:
            marker = getattr(action, "islandgp_env", None)
            if marker is None:
                continue
            value = getattr(args, action.dest, UNSET)
            if value is not UNSET and not (marker.kind == "list" and value is None):
                continue
            setattr(args, action.dest, _env_default(marker, where))


def _env_default(marker: EnvFlag, where: str) -> Any:
    raw = os.environ.get(marker.name) if marker.name else None
    if raw is None:
        return marker.default
    if marker.kind == "switch":
        return _env_value(marker, raw, parse_bool, where)
    if marker.kind == "list":
        items = [x.strip() for x in raw.split(",") if x.strip()]
        parse = marker.item_type or str
        return [_env_value(marker, item, parse, where) for item in items]
    return _env_value(marker, raw, marker.parse, where)


def _env_value(marker: EnvFlag, raw: str, parse: Callable[[str], Any], where: str) -> Any:
    try:
        value = parse(raw)
    except (argparse.ArgumentTypeError, ValueError) as exc:
        raise SettingsError(f"{marker.name}={raw!r} ({where} {marker.flag}): {exc}") from None
    if marker.choices is not None and value not in marker.choices:
        names = ", ".join(map(str, marker.choices))
        raise SettingsError(
            f"{marker.name}={raw!r} ({where} {marker.flag}): must be one of {names}"
        )
    return value


# --- types --------------------------------------------------------------------------------


def count(minimum: int | None = 0, maximum: int | None = None) -> Callable[[str], int]:
    """An integer in [minimum, maximum] (None: no bound on that side)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            if minimum is not None and maximum is not None:
                bound = f"{minimum}..{maximum}"
            else:
                bound = f">= {minimum}" if minimum is not None else f"<= {maximum}"
            raise argparse.ArgumentTypeError(f"{value} is out of range (must be {bound})")
        return value

    parse.__name__ = "integer"
    return parse


def number(
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> Callable[[str], float]:
    """A finite float in [minimum, maximum] (an open end with `low_open`/`high_open`)."""
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if value != value or value in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        below = minimum is not None and (value <= minimum if low_open else value < minimum)
        above = maximum is not None and (value >= maximum if high_open else value > maximum)
        if below or above:
            raise argparse.ArgumentTypeError(
                f"{value} is out of range (must be in {lo}{minimum}, {maximum}{hi})"
            )
        return value

    parse.__name__ = "number"
    return parse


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
