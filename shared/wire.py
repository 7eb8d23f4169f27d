"""One strict wire codec for every farm message, driven by the dataclass fields.

A message is a frozen dataclass deriving from :class:`WireMessage`; each field is named
once, in the dataclass. :meth:`WireMessage.to_wire` turns it into plain msgpack-ready
data; :meth:`WireMessage.from_wire` checks every field against its annotation with one
small table of decoders and raises :class:`~folifarm.shared.errors.MessageError` naming the
field on anything else (missing, mistyped — ``bool`` is never an ``int`` and vice versa —,
a non-finite float, an unknown enum value, a wrong array rank or shape). After decoding,
:meth:`WireMessage.wire_check` (override it) checks what spans fields.

Supported annotations: ``str``, ``int``, ``float`` (finite), ``bool``, ``bytes``, a
``StrEnum`` (its value), an ``NDArray`` (with :func:`array` metadata: dtype and rank), a
nested ``WireMessage``, ``tuple[X, ...]`` (a list), ``dict[str, Any]`` (a map, unchecked),
``X | None`` (nil), and fields with their own ``codec=(encode, decode)`` metadata.

Every ``str`` field holds at most :data:`MAX_STR` characters and every ``bytes`` field at
most :data:`MAX_BYTES` bytes unless its metadata says otherwise (:func:`bounded`); error
messages echo at most a short prefix of what arrived (:func:`~folifarm.shared.errors.clip`).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from enum import Enum
from functools import cache
from typing import Any, ClassVar, Self

import numpy as np

from folifarm.shared import codec
from folifarm.shared.errors import MessageError, clip

Decoder = Callable[[Any, str], Any]

MAX_STR = 256
"""Longest ``str`` field by default (characters)."""
MAX_BYTES = 32 * 2**20
"""Longest ``bytes`` field by default (bytes)."""


def bounded(max_len: int) -> dict[str, Any]:
    """Field metadata of a ``str``/``bytes`` field holding at most ``max_len``
    characters/bytes (instead of :data:`MAX_STR` / :data:`MAX_BYTES`)."""
    return {"max_len": int(max_len)}


def array(dtype: type, ndim: int) -> dict[str, Any]:
    """Field metadata of an array field: cast to ``dtype`` on decoding, rank ``ndim``."""
    return {"dtype": np.dtype(dtype), "ndim": ndim}


def custom(encode: Callable[[Any], Any], decode: Callable[[Any], Any]) -> dict[str, Any]:
    """Field metadata of a field with its own codec (``decode`` may raise
    ``ValueError``/``TypeError``/``IndexError``: it becomes a :class:`MessageError`)."""
    return {"codec": (encode, decode)}


OPTIONAL: dict[str, Any] = {"optional": True}
"""Field metadata of a field that may be absent on the wire (decoded as its default), for
fields added after a message was first published: older senders keep working."""


@cache
def _optional_fields(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls) if f.metadata.get("optional")}


def _type_error(name: str, value: Any) -> MessageError:
    return MessageError(f"field {name!r} has type {type(value).__name__}")


def _scalar(kind: type) -> Decoder:
    def dec(v: Any, name: str) -> Any:
        # bool is an int subclass: never accept it for a number (or a number for a bool)
        if isinstance(v, bool) is not (kind is bool) or not isinstance(v, kind):
            raise _type_error(name, v)
        return v
    return dec


def _float(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _type_error(name, v)
    if not math.isfinite(v):
        raise MessageError(f"field {name!r} is not finite")
    return float(v)


def _sized(kind: type, max_len: int) -> Decoder:
    base = _scalar(kind)

    def dec(v: Any, name: str) -> Any:
        base(v, name)
        if len(v) > max_len:
            unit = "characters" if kind is str else "bytes"
            raise MessageError(f"field {name!r} holds {len(v)} {unit}, more than the "
                               f"{max_len} allowed")
        return v
    return dec


def _enum(kind: type[Enum]) -> Decoder:
    def dec(v: Any, name: str) -> Any:
        try:
            return kind(_sized(str, MAX_STR)(v, name))
        except ValueError:
            raise MessageError(f"field {name!r}: unknown value {clip(repr(v))}") from None
    return dec


def _ndarray(meta: typing.Mapping[str, Any]) -> Decoder:
    dtype, ndim = meta.get("dtype"), meta.get("ndim")

    def dec(v: Any, name: str) -> Any:
        if not isinstance(v, np.ndarray):
            raise _type_error(name, v)
        if ndim is not None and v.ndim != ndim:
            raise MessageError(f"field {name!r} must have {ndim} dimensions, has {v.ndim}")
        if dtype is not None and v.dtype != dtype:
            if v.dtype.kind not in "biuf":
                raise MessageError(f"field {name!r} has dtype {v.dtype}")
            v = v.astype(dtype)
        return v
    return dec


def _decoder(tp: Any, meta: typing.Mapping[str, Any]) -> Decoder:
    """The decoder of one annotation (the table)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (types.UnionType, typing.Union):
        inner = [a for a in args if a is not type(None)]
        if len(inner) != 1 or len(args) != 2:
            raise TypeError(f"unsupported union {tp}")
        dec = _decoder(inner[0], meta)
        return lambda v, name: None if v is None else dec(v, name)
    if origin is tuple:
        item = _decoder(args[0], {k: v for k, v in meta.items() if k == "max_len"})

        def dec_tuple(v: Any, name: str) -> tuple[Any, ...]:
            if not isinstance(v, list | tuple):
                raise _type_error(name, v)
            return tuple(item(x, f"{name}[{i}]") for i, x in enumerate(v))
        return dec_tuple
    if origin is dict:
        return _scalar(dict)
    if tp is np.ndarray or origin is np.ndarray:
        return _ndarray(meta)
    if tp is float:
        return _float
    if isinstance(tp, type) and issubclass(tp, Enum):
        return _enum(tp)
    if isinstance(tp, type) and issubclass(tp, WireMessage):
        def dec_nested(v: Any, name: str) -> Any:
            if not isinstance(v, dict):
                raise _type_error(name, v)
            return tp.from_wire(v)
        return dec_nested
    if tp is str:
        return _sized(str, meta.get("max_len", MAX_STR))
    if tp is bytes:
        return _sized(bytes, meta.get("max_len", MAX_BYTES))
    if tp in (int, bool):
        return _scalar(tp)
    raise TypeError(f"no wire decoder for {tp!r}")


@cache
def _schema(cls: type) -> tuple[tuple[str, Decoder, Callable[[Any], Any] | None], ...]:
    """(name, decoder, custom encoder) per field of a message class (immutable, per class)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if "codec" in f.metadata:
            enc, raw_dec = f.metadata["codec"]

            def dec(v: Any, name: str, _d: Any = raw_dec) -> Any:
                try:
                    return _d(v)
                except (ValueError, TypeError, IndexError, KeyError) as exc:
                    raise MessageError(f"field {name!r}: {clip(str(exc), 200)}") from exc
            out.append((f.name, dec, enc))
        else:
            out.append((f.name, _decoder(hints[f.name], f.metadata), None))
    return tuple(out)


def _out(v: Any) -> Any:
    if isinstance(v, WireMessage):
        return v.to_wire()
    if isinstance(v, Enum):
        return v.value
    if isinstance(v, tuple):
        return [_out(x) for x in v]
    return v


class WireMessage:
    """Mixin of the farm's frozen message dataclasses (see the module docstring). Classes
    sent on their own set ``KIND`` (the envelope's ``type``) and use :meth:`encode` /
    :meth:`decode`; nested ones (a job, a result, a worker entry) need none."""

    KIND: ClassVar[str] = ""

    def to_wire(self) -> dict[str, Any]:
        return {name: (enc(getattr(self, name)) if enc else _out(getattr(self, name)))
                for name, _, enc in _schema(type(self))}

    @classmethod
    def from_wire(cls, body: Any) -> Self:
        if not isinstance(body, dict):
            raise MessageError(f"{cls.__name__}: body is not a mapping")
        values = {}
        optional = _optional_fields(cls)
        for name, dec, _ in _schema(cls):
            if name not in body:
                if name in optional:
                    values[name] = optional[name]
                    continue
                raise MessageError(f"field {name!r} missing")
            values[name] = dec(body[name], name)
        try:
            msg = cls(**values)
        except MessageError:
            raise
        except (ValueError, TypeError) as exc:
            raise MessageError(f"{cls.__name__}: {clip(str(exc), 200)}") from exc
        msg.wire_check()
        return msg

    def wire_check(self) -> None:
        """Checks spanning several fields, after decoding (raise :class:`MessageError`)."""

    def encode(self) -> bytes:
        return codec.pack(self.KIND, self.to_wire())

    @classmethod
    def decode(cls, payload: bytes) -> Self:
        body = codec.unpack(payload, cls.KIND)
        try:
            return cls.from_wire(body)
        except MessageError:
            raise
        except Exception as exc:  # a receiver must keep serving whatever arrived
            raise MessageError(f"malformed {cls.KIND}: {type(exc).__name__}: "
                               f"{clip(str(exc), 200)}") from exc
