"""The manipulated object's forms (issue 24, boxes): ``{radius, height}`` (the original
cylinder), ``{cylinder: {radius, height}}`` and ``{box: [x, y, z]}``; each parses to the
same frozen, tagged description, serialises back, and each bad form names its field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from folifarm.shared.errors import SceneError
from folifarm.shared.scene import (
    BoxGeometry,
    CylinderGeometry,
    ManipulatedObject,
    ObjectShapeKind,
    object_from_dict,
    scene_from_dict,
)


def test_the_two_cylinder_forms_are_one_object() -> None:
    old = object_from_dict({"name": "cup", "radius": 0.035, "height": 0.1})
    new = object_from_dict({"name": "cup", "cylinder": {"radius": 0.035, "height": 0.1}})
    assert old == new == ManipulatedObject.cylinder("cup", 0.035, 0.1)
    assert old.kind is ObjectShapeKind.CYLINDER and isinstance(old.geometry, CylinderGeometry)
    assert old.radius == old.footprint_radius == 0.035 and old.height == 0.1
    # the original layout is what a cylinder serialises to (problem bytes unchanged)
    assert new.to_dict() == {"name": "cup", "radius": 0.035, "height": 0.1}
    s = old.shape
    assert (s.kind, s.radius, s.length) == ("cylinder", 0.035, 0.1)


def test_a_box_object() -> None:
    box = object_from_dict({"name": "brick", "box": [0.05, 0.04, 0.12]})
    assert box.kind is ObjectShapeKind.BOX and isinstance(box.geometry, BoxGeometry)
    assert box.geometry.size == (0.05, 0.04, 0.12) and box.height == 0.12
    assert box.footprint_radius == pytest.approx(np.hypot(0.05, 0.04) / 2)
    assert (box.shape.kind, box.shape.size) == ("box", (0.05, 0.04, 0.12))
    np.testing.assert_allclose(box.X_ObjectShape[:3, 3], [0.0, 0.0, 0.06])  # centre above base
    assert object_from_dict(box.to_dict()) == box
    with pytest.raises(AttributeError, match="no radius"):
        _ = box.radius
    with pytest.raises(dataclasses.FrozenInstanceError):
        box.name = "other"  # type: ignore[misc]


def test_a_scene_round_trips_its_box() -> None:
    raw = {"obstacles": [{"name": "table", "box": [1, 1, 0.05], "xyz": [0.4, 0, -0.025]}],
           "supports": [{"name": "top", "top_of": "table"}],
           "object": {"name": "brick", "box": [0.05, 0.05, 0.12]}}
    scene = scene_from_dict(raw)
    assert scene_from_dict(scene.to_dict()).object == scene.object


@pytest.mark.parametrize("obj, field, words", [
    ({"box": [0.05, 0.0, 0.1]}, "scene.object.box[1]", "must be positive"),
    ({"box": [0.05, -0.02, 0.1]}, "scene.object.box[1]", "must be positive"),
    ({"box": [0.05, "wide", 0.1]}, "scene.object.box[1]", "expected a number"),
    ({"box": [0.05, True, 0.1]}, "scene.object.box[1]", "expected a number"),
    ({"box": [0.05, float("nan"), 0.1]}, "scene.object.box[1]", "NaN"),
    ({"box": [0.05, 0.05]}, "scene.object.box", "3 numbers"),
    ({"box": 0.05}, "scene.object.box", "3 numbers"),
    ({"box": [0.05, 0.05, 0.1], "cylinder": {"radius": 0.03, "height": 0.1}},
     "scene.object", "both a cylinder and a box"),
    ({"box": [0.05, 0.05, 0.1], "radius": 0.03, "height": 0.1},
     "scene.object", "both a radius/height and a box"),
    ({"cylinder": {"radius": 0.03}}, "scene.object.cylinder.height", "expected a number"),
    ({"cylinder": {"radius": 0.03, "height": 0.1, "length": 1}},
     "scene.object.cylinder.length", "unknown key"),
    ({"cylinder": [0.03, 0.1]}, "scene.object.cylinder", "expected a mapping"),
    ({"sphere": {"radius": 0.03}}, "scene.object.sphere", "unknown key"),
    ({"radius": -0.03, "height": 0.1}, "scene.object.radius", "must be positive"),
])
def test_bad_objects_name_their_field(obj: dict, field: str, words: str) -> None:
    with pytest.raises(SceneError) as info:
        object_from_dict({"name": "o", **obj})
    assert info.value.field == field and words in info.value.message, str(info.value)
    assert "\n" not in str(info.value)
