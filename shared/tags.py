"""Tags of sampled configurations (paper Sec. IV-A, SPEC §4).

Stored as ``uint8`` arrays on the wire; the numeric values are part of the protocol.
"""

from __future__ import annotations

from enum import IntEnum


class SampleTag(IntEnum):
    VALID = 0
    #: arm vs environment, arm self collision, or out of joint limits
    ROBOT_ENV_COLLISION = 1
    #: held/placed object vs arm or environment
    OBJECT_COLLISION = 2
    #: projection onto the manifold failed or the tolerance is exceeded
    CONSTRAINT_VIOLATION = 3
