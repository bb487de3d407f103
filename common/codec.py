"""Versioned msgpack maps: the envelope of every message and of checkpoints.

Every message is a msgpack map with `v` (schema version) and `type`. `decode` checks
size, version, type and shape and raises MessageError naming the fault.
"""

from __future__ import annotations

from typing import Any

import msgpack

from islandgp.common.errors import IslandGPError

SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


class MessageError(IslandGPError, ValueError):
    """A message is malformed, too large, of another version or of an unexpected type."""


def encode(type_: str, body: dict[str, Any]) -> bytes:
    return msgpack.packb({"v": SCHEMA_VERSION, "type": type_, **body}, use_bin_type=True)


def decode(blob: bytes, expect: str, max_bytes: int = MAX_MESSAGE_BYTES) -> dict[str, Any]:
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise MessageError("message must be bytes")
    if len(blob) > max_bytes:
        raise MessageError(f"message of {len(blob)} bytes exceeds the limit of {max_bytes}")
    try:
        msg = msgpack.unpackb(
            bytes(blob),
            raw=False,
            strict_map_key=True,
            max_bin_len=max_bytes,
            max_str_len=max_bytes,
        )
    except Exception as exc:  # msgpack raises several unrelated types
        raise MessageError(f"not msgpack: {exc}") from None
    if not isinstance(msg, dict):
        raise MessageError("message must be a map")
    if msg.get("v") != SCHEMA_VERSION:
        raise MessageError(f"schema version {msg.get('v')!r}, expected {SCHEMA_VERSION}")
    if msg.get("type") != expect:
        raise MessageError(f"message type {msg.get('type')!r}, expected {expect!r}")
    return msg


def require(msg: dict, key: str, kind: type | tuple[type, ...]) -> Any:
    if key not in msg:
        raise MessageError(f"field {key!r} is missing")
    if not isinstance(msg[key], kind) or isinstance(msg[key], bool) and kind is not bool:
        raise MessageError(f"field {key!r} has the wrong type {type(msg[key]).__name__}")
    return msg[key]
