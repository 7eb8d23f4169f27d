"""Roadmap file: round trip, versioning, bad input (SPEC §3; issue 4 item 4)."""

from __future__ import annotations

import io
import json
from dataclasses import asdict

import numpy as np
import pytest

from folifarm.coordinator.roadmap import FORMAT_VERSION, Roadmap, RoadmapError
from folifarm.coordinator.roadmap_graph import build_graph


def test_save_load_round_trip_is_identical(small, tmp_path) -> None:
    rm = small.built.roadmap
    path = tmp_path / "rm.npz"
    size = rm.save(path)
    assert size == path.stat().st_size > 0
    back = Roadmap.load(path)
    for name in ("means", "covariances", "precision_cholesky", "weights", "log_det",
                 "log_prior"):
        np.testing.assert_array_equal(getattr(back.components, name),
                                      getattr(rm.components, name))
    np.testing.assert_array_equal(back.graph.edges, rm.graph.edges)
    np.testing.assert_array_equal(back.graph.counts, rm.graph.counts)
    np.testing.assert_array_equal(back.labels, rm.labels)
    np.testing.assert_array_equal(back.path_offsets, rm.path_offsets)
    assert back.metadata == rm.metadata
    np.testing.assert_array_equal(back.lookup(small.dataset.waypoints), rm.labels)
    m = back.metadata
    assert m.robot == "panda" and m.joint_names == tuple(small.robot.joint_names)
    np.testing.assert_array_equal(m.lower, small.robot.lower)
    assert m.n_paths == small.dataset.n_paths and m.n_waypoints == small.dataset.n_waypoints
    assert m.dataset_seed == 11 and m.fit_seed == 5
    assert set(m.build_seconds) == {"paths", "fit", "predict", "edges", "total"}
    assert m.versions["sklearn"]


def test_rebuilding_edges_for_another_threshold(small) -> None:
    rm = small.built.roadmap
    two = rm.with_min_transitions(2)
    ref = build_graph(rm.labels, rm.path_offsets, rm.n_components, 2)
    np.testing.assert_array_equal(two.graph.edges, ref.edges)
    assert two.metadata.min_transitions == 2
    assert two.graph.n_edges <= rm.graph.n_edges
    assert np.all(two.graph.counts >= 2)


def test_other_format_version_is_refused(small, tmp_path) -> None:
    rm = small.built.roadmap
    path = tmp_path / "rm.npz"
    rm.save(path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(bytes(arrays["metadata_json"]).decode())
    meta["format_version"] = FORMAT_VERSION + 1
    arrays["metadata_json"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    with pytest.raises(RoadmapError, match="format version"):
        Roadmap.load(path)


def test_missing_or_garbage_files_raise_roadmap_error(tmp_path) -> None:
    with pytest.raises(RoadmapError, match="not found"):
        Roadmap.load(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(RoadmapError, match="not a roadmap"):
        Roadmap.load(bad)


def test_lookup_rejects_wrong_width(small) -> None:
    with pytest.raises(RoadmapError):
        small.built.roadmap.lookup(np.zeros((3, 6)))


def test_metadata_json_is_plain(small) -> None:
    d = json.loads(small.built.roadmap.metadata.to_json())
    assert d == json.loads(json.dumps(asdict(small.built.roadmap.metadata)))
