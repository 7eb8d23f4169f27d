"""The one msgpack encode/decode seam, with numpy arrays and a schema version.

Arrays travel as ``{"__nd__": [dtype, shape, bytes]}`` (C order, little endian).
:func:`pack` wraps a payload as ``{"schema": SCHEMA_VERSION, "type": kind, "body": …}``;
:func:`unpack` checks both and raises :class:`MessageError` on anything malformed.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

from folifarm.shared.errors import MessageError, clip

SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 2**20
"""Largest payload decoded at all (bytes); a larger one is refused unread."""
_ALLOWED_DTYPES = {"<f8", "<f4", "<i8", "<i4", "|u1", "<u4", "|b1", "<u8"}


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        dt = arr.dtype.newbyteorder("<") if arr.dtype.byteorder == ">" else arr.dtype
        arr = arr.astype(dt, copy=False)
        return {"__nd__": [arr.dtype.str, list(arr.shape), arr.tobytes()]}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _hook(obj: dict[Any, Any]) -> Any:
    if "__nd__" in obj and len(obj) == 1:
        try:
            dtype, shape, raw = obj["__nd__"]
            if dtype not in _ALLOWED_DTYPES:
                raise MessageError(f"array dtype {clip(repr(dtype))} not allowed")
            return np.frombuffer(raw, dtype=np.dtype(dtype)).reshape(shape).copy()
        except MessageError:
            raise
        except Exception as exc:
            raise MessageError(f"malformed array: {clip(str(exc))}") from exc
    return obj


def encode(value: Any) -> bytes:
    return msgpack.packb(value, default=_default, use_bin_type=True)


def decode(payload: bytes) -> Any:
    if len(payload) > MAX_MESSAGE_BYTES:
        raise MessageError(f"payload of {len(payload)} bytes is larger than the "
                           f"{MAX_MESSAGE_BYTES} bytes allowed")
    try:
        return msgpack.unpackb(payload, object_hook=_hook, raw=False, strict_map_key=False)
    except MessageError:
        raise
    except Exception as exc:
        raise MessageError(f"payload is not valid msgpack: {clip(str(exc))}") from exc


def pack(kind: str, body: Any) -> bytes:
    return encode({"schema": SCHEMA_VERSION, "type": kind, "body": body})


def unpack(payload: bytes, kind: str) -> Any:
    msg = decode(payload)
    if not isinstance(msg, dict):
        raise MessageError("message is not a mapping")
    if msg.get("schema") != SCHEMA_VERSION:
        raise MessageError(f"schema version {clip(repr(msg.get('schema')))}, expected "
                           f"{SCHEMA_VERSION}")
    if msg.get("type") != kind:
        raise MessageError(f"message type {clip(repr(msg.get('type')))}, expected {kind!r}")
    return msg.get("body")
