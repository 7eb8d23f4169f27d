"""Scene descriptions: file loading, supports and clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from folifarm.shared.collision import CollisionWorld
from folifarm.shared.errors import SceneError
from folifarm.shared.robot import home_configuration, load_panda
from folifarm.shared.scene import load_scene, scene_from_dict

RAW = {"obstacles": [{"name": "table", "box": [1.0, 1.0, 0.05], "xyz": [0.5, 0.0, -0.025]},
                     {"name": "shelf", "box": [0.3, 0.6, 0.02], "xyz": [0.6, 0.0, 0.3],
                      "rpy": [0.0, 0.0, 0.5]},
                     {"name": "pole", "cylinder": {"radius": 0.02, "length": 0.4},
                      "xyz": [0.3, 0.4, 0.2]}],
       "supports": [{"name": "top", "top_of": "table"}, {"name": "board", "top_of": "shelf"}],
       "object": {"name": "cup", "radius": 0.035, "height": 0.1}}


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_load_scene_file(tmp_path: Path, suffix: str) -> None:
    import yaml

    p = tmp_path / f"scene{suffix}"
    p.write_text(json.dumps(RAW) if suffix == ".json" else yaml.safe_dump(RAW))
    scene = load_scene(p)
    assert [o.name for o in scene.obstacles] == ["table", "shelf", "pole"]
    top = scene.support("top")
    assert top.height == pytest.approx(0.0)
    assert top.x_range == pytest.approx((0.0, 1.0)) and top.y_range == pytest.approx((-0.5, 0.5))
    board = scene.support("board")
    assert board.height == pytest.approx(0.31)
    assert board.contains_xy(0.6, 0.0) and not board.contains_xy(0.0, 0.0)
    assert scene.object.radius == 0.035
    # the same description builds a Coal world in which the home pose is free
    assert CollisionWorld(load_panda(), scene).is_free(home_configuration())
    # and round-trips through plain data
    again = scene_from_dict(scene.to_dict())
    np.testing.assert_allclose(again.obstacle("shelf").X_WorldShape,
                               scene.obstacle("shelf").X_WorldShape)


@pytest.mark.parametrize("mutate, field", [
    (lambda r: r["obstacles"][0].update(box=[1.0, -1.0, 0.05]), "scene.obstacles[0].box[1]"),
    (lambda r: r["obstacles"][0].pop("box"), "scene.obstacles[0]"),
    (lambda r: r["supports"][0].update(top_of="floor"), "scene.supports[0].top_of"),
    (lambda r: r["supports"].append({"name": "x", "top_of": "pole"}), "scene.supports[2]"),
    (lambda r: r["object"].update(radius=float("nan")), "scene.object.radius"),
    (lambda r: r["obstacles"].append(dict(r["obstacles"][0])), "scene.obstacles[3].name"),
    (lambda r: r["obstacles"][2].update(mesh={"file": "nope.stl"}), "scene.obstacles[2]"),
])
def test_bad_scene(mutate, field: str) -> None:
    raw = json.loads(json.dumps(RAW))
    mutate(raw)
    with pytest.raises(SceneError) as info:
        scene_from_dict(raw)
    assert info.value.field == field


def test_missing_support_lookup_names_known_ones() -> None:
    with pytest.raises(SceneError, match="known: top, board"):
        scene_from_dict(RAW).support("attic")
    with pytest.raises(SceneError, match="cannot read"):
        load_scene("/nonexistent/scene.yaml")
