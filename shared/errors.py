"""Exception hierarchy of folifarm.

Every error a user can cause by bad input derives from :class:`FolifarmError`; the CLI turns
it into one line on stderr and exit code 2.
"""

from __future__ import annotations


def clip(text: str, n: int = 60) -> str:
    """At most ``n`` characters of ``text`` (an input echoed in an error message), with
    ``…(+k chars)`` saying how much was cut."""
    return text if len(text) <= n else f"{text[:n]}…(+{len(text) - n} chars)"


class FolifarmError(Exception):
    """Base of every error folifarm raises on purpose."""


class ProblemError(FolifarmError):
    """A problem file or problem description is malformed or inconsistent.

    ``field`` names the offending entry as a dotted path (``foliations[1].kind``).
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class SceneError(ProblemError):
    """A scene description is malformed (bad shape, missing support, bad pose)."""


class ConfigurationError(FolifarmError):
    """A joint configuration is malformed: wrong length, NaN/inf, outside joint limits."""


class MessageError(FolifarmError):
    """A wire message failed to decode or has the wrong schema version."""


class UnknownNameError(FolifarmError):
    """A name (problem, planner, robot) is not one of the known ones."""

    def __init__(self, kind: str, name: str, known: list[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = known
        super().__init__(f"unknown {kind} {clip(repr(name))}; known: {', '.join(known)}")


class OptionError(FolifarmError):
    """An option of a solve (or another options object) has a bad value; ``field`` names
    it as the options' field (``seed``), which the CLI prints as its own flag (``--seed``).
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field} {message}")
