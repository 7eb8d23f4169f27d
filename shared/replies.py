"""Zenoh reply/decode helpers shared by the farm's queryables and queriers (the
dispatcher, the coordinator service, the worker and the client).

They only move bytes: a payload out of a sample, query or reply; a reply or an error reply
into a query (the query is dropped afterwards, whatever happened: a querier that went away
is not an error of the server); an error reply back into a typed
:class:`~folifarm.shared.messages.ErrorReply`.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Any

from folifarm.shared.errors import MessageError, clip
from folifarm.shared.messages import ErrorCode, ErrorReply

log = logging.getLogger("folifarm.replies")


def payload_of(obj: Any) -> bytes:
    """The payload bytes of a Zenoh sample, query or reply sample (``b""`` if none)."""
    p = obj.payload
    return b"" if p is None else p.to_bytes()


def reply_more(query: Any, key: str, payload: bytes) -> bool:
    """Answer ``query`` on ``key`` and keep it open for a further reply (a result asking
    for its next job: the acknowledgement first, the offer later); whether it went out."""
    try:
        query.reply(key, payload)
        return True
    except Exception as exc:  # the querier may have gone
        log.debug("reply on %s failed: %s", key, exc)
        return False


def reply_ok(query: Any, key: str, payload: bytes) -> None:
    """Answer ``query`` on ``key`` and drop it."""
    try:
        reply_more(query, key, payload)
    finally:
        with contextlib.suppress(Exception):
            query.drop()


MAX_ERROR_CHARS = 300
"""Longest message of an error reply (longer ones are cut: never echo a whole input)."""


def reply_error(query: Any, code: ErrorCode, message: str) -> None:
    """Answer ``query`` with an :class:`ErrorReply` (its message cut to
    :data:`MAX_ERROR_CHARS`) and drop it."""
    try:
        query.reply_err(ErrorReply(code, clip(message, MAX_ERROR_CHARS)).encode())
    except Exception as exc:
        log.debug("error reply failed: %s", exc)
    finally:
        with contextlib.suppress(Exception):
            query.drop()


def error_of(reply: Any) -> ErrorReply:
    """The :class:`ErrorReply` of a Zenoh error reply (``reply.ok is None``); an
    undecodable one becomes ``MALFORMED`` with a message saying so, quoting the start of the
    payload (Zenoh itself answers some failed queries, e.g. ``Timeout``, with plain text)."""
    raw = payload_of(reply.err)
    try:
        return ErrorReply.decode(raw)
    except MessageError as exc:
        text = raw[:80].decode("utf-8", "replace")
        return ErrorReply(ErrorCode.MALFORMED, f"undecodable error reply ({exc}); it reads "
                                               f"{text!r} (from Zenoh or a foreign peer, not "
                                               "a folifarm error message)")
