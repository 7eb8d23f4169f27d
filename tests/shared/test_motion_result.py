"""The motion result: msgpack-ready arrays, round trip, counts."""

from __future__ import annotations

import numpy as np

from folifarm.shared import codec
from folifarm.shared.motion_result import MotionResult, MotionStatus, path_length
from folifarm.shared.tags import SampleTag


def test_result_round_trips_through_msgpack():
    r = MotionResult(MotionStatus.TIMEOUT, np.empty((0, 7)), 0.0, 12, 2.0,
                     np.arange(21, dtype=float).reshape(3, 7),
                     np.array([0, 3, 3], dtype=np.uint8), "timeout")
    back = MotionResult.from_wire(codec.unpack(codec.pack("motion_result", r.to_wire()),
                                               "motion_result"))
    assert back.status is MotionStatus.TIMEOUT and not back.solved
    np.testing.assert_array_equal(back.samples, r.samples)
    assert back.tags.dtype == np.uint8 and back.samples.dtype == np.float64
    assert back.tag_counts()[SampleTag.CONSTRAINT_VIOLATION] == 2
    assert back.path.shape == (0, 7)


def test_path_length_is_the_sum_of_segment_norms():
    p = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])
    assert path_length(p) == 6.0
    assert path_length(p[:1]) == 0.0
