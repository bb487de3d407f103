"""Errors raised by the engine. Each subclasses a built-in so callers can catch broadly."""

from __future__ import annotations


class IslandGPError(Exception):
    """Base of every error islandgp raises on purpose (user-facing, one clear line)."""


class RoomError(IslandGPError, ValueError):
    """A room file or room description is invalid; the message names the file and fault."""

    def __init__(self, source: str, fault: str) -> None:
        self.source = source
        self.fault = fault
        super().__init__(f"{source}: {fault}")


class ProgramError(IslandGPError, ValueError):
    """A program text or array is invalid; carries the 0-based offset of the fault."""

    def __init__(self, offset: int, reason: str, text: str | None = None) -> None:
        self.offset = offset
        self.reason = reason
        self.text = text
        super().__init__(f"at offset {offset}: {reason}")


class RoomSetError(IslandGPError, LookupError):
    """A room set, room name or room path could not be resolved."""


class SettingsError(IslandGPError, ValueError):
    """A setting is invalid (wraps pydantic validation errors into one line)."""


class IslandsFailed(IslandGPError, RuntimeError):
    """No island of a local archipelago reported a generation: the message names each
    island's cause (from its final status, or the last error line of its log)."""
