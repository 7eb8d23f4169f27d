"""Error replies that are not folifarm's own: the client's message quotes them."""

from __future__ import annotations

from dataclasses import dataclass

import zenoh

from folifarm.shared.messages import ErrorCode, ErrorReply
from folifarm.shared.replies import error_of


@dataclass
class _Err:
    payload: zenoh.ZBytes


@dataclass
class _Reply:
    err: _Err


def test_a_folifarm_error_reply_decodes_to_its_code() -> None:
    reply = _Reply(_Err(zenoh.ZBytes(ErrorReply(ErrorCode.BUSY, "full").encode())))
    assert error_of(reply) == ErrorReply(ErrorCode.BUSY, "full")


def test_a_plain_text_error_reply_is_quoted() -> None:
    """Zenoh answers some failed queries with plain text (``Timeout``): msgpack reads the
    'T' as a number and stops at 'imeout' ('extra data'); the message must say what came."""
    err = error_of(_Reply(_Err(zenoh.ZBytes(b"Timeout"))))
    assert err.code is ErrorCode.MALFORMED
    assert "'Timeout'" in err.message and "not a folifarm error message" in err.message
