"""Box objects in construction (issue 24): grasps close on a pair of parallel vertical faces
that fits between the locked finger pads, placements and slides keep the box's footprint on
the support, and every bad box is refused at parse time with one line naming its field
(exit code 2, nothing left in the cache)."""

from __future__ import annotations

import copy
import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from folifarm.cli import main
from folifarm.coordinator.construction.grasps import (
    box_grasps,
    finger_gap,
    object_grasps,
    side_grasps,
)
from folifarm.coordinator.construction.placements import placements
from folifarm.coordinator.construction.spec import PlacementSpec, spec_from_dict
from folifarm.shared.errors import ProblemError
from folifarm.shared.problem import support_region
from folifarm.shared.robot import FINGER_OPENING_M
from folifarm.shared.scene import ManipulatedObject

CLEARANCE = 0.003  # m: the construction's default (the motion planner's margin)


def _simple_box() -> dict:
    text = (resources.files("folifarm.shared") / "problems" / "simple-box.yaml").read_text()
    return yaml.safe_load(text)


def _contacts_on_opposite_faces(X: np.ndarray, size: tuple[float, float, float]) -> float:
    """The separation of the faces the pads of grasp ``X`` (``X_ObjectHand``) close on,
    after checking that both pad contacts lie on a face of the box."""
    half = np.asarray(size) / 2
    y = X[:3, 1]  # closing axis: a horizontal face normal
    axis = int(np.argmax(np.abs(y)))
    assert axis in (0, 1) and abs(abs(y[axis]) - 1.0) < 1e-12
    sep = float(size[axis])
    for sign in (-1.0, 1.0):
        p = X[:3, 3] + sign * (sep / 2) * y  # where the pad meets the face
        assert abs(abs(p[axis]) - half[axis]) < 1e-12  # on the face plane ...
        other = 1 - axis
        assert abs(p[other]) <= half[other] and 0.0 < p[2] < size[2]  # ... inside the face
    # the approach is normal to the closing axis and points toward the box
    assert abs(X[:3, 2] @ y) < 1e-12 and X[:3, 2] @ np.r_[X[:2, 3], 0.0] < 0
    return sep


@pytest.mark.parametrize("size, sides", [
    ((0.05, 0.05, 0.12), 4),   # a square box: every side
    ((0.03, 0.07, 0.10), 4),   # 0.07 + 2 x 3 mm still fits the 8 cm opening
    ((0.03, 0.09, 0.10), 2),   # only the 3 cm pair: approached from +-y
    ((0.076, 0.03, 0.10), 2),  # 7.6 cm: 2 mm short of the clearance, so only the 3 cm pair
])
def test_box_grasps_close_on_opposite_faces_within_the_opening(size, sides) -> None:
    heights, pitches = (0.04, 0.07), (0.0, 30.0)
    G = box_grasps(size, 100, heights, pitches, (0.0, 360.0), FINGER_OPENING_M, CLEARANCE)
    assert G.shape == (sides * len(heights) * len(pitches), 4, 4)
    for X in G:
        np.testing.assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=1e-12)
        sep = _contacts_on_opposite_faces(X, size)
        assert sep + 2 * CLEARANCE <= finger_gap(FINGER_OPENING_M) + 1e-12 == 0.08 + 1e-12
    # the knobs: count cuts, the yaw range picks the sides, heights are along the face
    assert len(box_grasps(size, 5, heights, pitches, (0.0, 360.0), FINGER_OPENING_M,
                          CLEARANCE)) == 5
    assert set(np.round(G[:, 2, 3] - 0.012 * np.sin(np.deg2rad(
        np.tile(pitches, len(G) // 2))), 9)) == set(heights)


def test_yaw_range_picks_the_sides_and_a_cylinder_is_as_before() -> None:
    G = box_grasps((0.05, 0.05, 0.12), 100, (0.06,), (0.0,), (60.0, 300.0),
                   FINGER_OPENING_M, CLEARANCE)
    yaws = np.rad2deg(np.arctan2(-G[:, 1, 2], -G[:, 0, 2])) % 360  # from -approach
    np.testing.assert_allclose(yaws, [90.0, 180.0, 270.0], atol=1e-9)
    cup = ManipulatedObject.cylinder("cup", 0.035, 0.1)
    args = (100, (0.06, 0.08), (0.0, 30.0), (60.0, 300.0))
    assert object_grasps(cup, *args, FINGER_OPENING_M, CLEARANCE).tobytes() == \
        side_grasps(*args).tobytes()


def test_simple_box_spec_builds_grasps_and_placements_inside_the_footprint() -> None:
    spec = spec_from_dict(_simple_box())
    obj, scene = spec.scene.object, spec.scene
    half_diag = np.hypot(0.05, 0.05) / 2
    assert obj.footprint_radius == pytest.approx(half_diag)
    s = scene.support("table_top")
    lo_x, hi_x, lo_y, hi_y = support_region(scene, "table_top")
    assert (lo_x, hi_y) == pytest.approx((s.x_range[0] + half_diag, s.y_range[1] - half_diag))
    # a pose closer to the edge than the half-diagonal overhangs under some yaw: refused
    edge = s.y_range[1] - half_diag + 0.002
    with pytest.raises(ProblemError, match="overhangs"):
        placements(scene, PlacementSpec("table_top", ((0.5, edge, 0.0),)), "f")
    X = placements(scene, PlacementSpec("table_top", ((0.5, edge - 0.004, 0.3),)), "f")
    assert X.shape == (1, 4, 4) and X[0, 2, 3] == pytest.approx(s.height + 0.005)
    grid = placements(scene, PlacementSpec("table_top", grid=(-0.2, 1.0, 0.7, 0.8, 0.01)), "f")
    assert (grid[:, 1, 3] <= hi_y + 1e-9).all() and (grid[:, 0, 3] >= lo_x - 1e-9).all()


def _refused(raw: dict) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        spec_from_dict(raw)
    assert "\n" not in str(info.value)
    return info.value


def test_no_grasp_fits() -> None:
    raw = _simple_box()
    raw["scene"]["object"] = {"name": "crate", "box": [0.09, 0.10, 0.12]}
    err = _refused(raw)
    assert err.field == "scene.object.box" and err.message.startswith("no grasp fits")
    assert "0.09 x 0.1 m" in err.message and "0.08 m opening" in err.message
    # fingers locked narrower: the 5 cm box no longer fits either
    raw = _simple_box()
    raw["robot"] = {"name": "panda", "finger_opening": 0.02}
    assert _refused(raw).field == "scene.object.box"
    # a fitting pair, but never approached from the grasp foliation's yaw range
    raw = _simple_box()
    raw["scene"]["object"]["box"] = [0.05, 0.09, 0.12]  # only the 5 cm pair: from 90/270
    raw["foliations"][1]["grasps"]["yaw_range_deg"] = [150.0, 210.0]
    err = _refused(raw)
    assert err.field == "foliations[1].grasps.yaw_range_deg" and "no grasp fits" in err.message
    # heights are checked against the box's own height
    raw = _simple_box()
    raw["foliations"][1]["grasps"]["heights"] = [0.06, 0.13]
    assert _refused(raw).field == "foliations[1].grasps.heights[1]"


BAD = {
    "non-positive extent": ({"box": [0.05, 0.0, 0.12]}, "scene.object.box[1]"),
    "non-numeric extent": ({"box": [0.05, "x", 0.12]}, "scene.object.box[1]"),
    "too wide on every axis": ({"box": [0.08, 0.2, 0.12]}, "scene.object.box"),
    "cylinder and box": ({"box": [0.05, 0.05, 0.12],
                          "cylinder": {"radius": 0.03, "height": 0.1}}, "scene.object"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_problems_show_refuses_a_bad_box(case: str, tmp_path: Path, capsys,
                                         monkeypatch) -> None:
    obj, field = BAD[case]
    raw = copy.deepcopy(_simple_box())
    raw["name"] = "bad-box"
    raw["scene"]["object"] = {"name": "box", **obj}
    path = tmp_path / "bad-box.yaml"
    path.write_text(yaml.safe_dump(raw))
    cache = tmp_path / "cache"
    monkeypatch.setenv("FOLIFARM_CACHE_DIR", str(cache))
    assert main(["problems", "show", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field + ":" in err[0], err
    assert not cache.exists() or not any(cache.rglob("*"))  # nothing half-built


def test_problems_show_a_box(capsys, built_problems) -> None:
    built_problems("simple-box")
    assert main(["problems", "show", "simple-box", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["object"] == {"kind": "box", "name": "box", "box": [0.05, 0.05, 0.12]}
    assert out["cached"] is True and out["n_intersections"] > 0
    assert main(["problems", "show", "simple-box"]) == 0
    assert "object: box (box 0.05 x 0.05 x 0.12 m)" in capsys.readouterr().out


def test_a_built_box_problem_travels_as_bytes(built_problems) -> None:
    """The problem bytes a client sends a farm (docs/protocol.md) carry the box."""
    from folifarm.shared.problem import Problem

    problem = built_problems("simple-box")
    back = Problem.from_bytes(problem.to_bytes())
    assert back.scene.object == problem.scene.object == ManipulatedObject.box(
        "box", (0.05, 0.05, 0.12))
