"""The counted-feedback path (workers classify, the coordinator adds ``[K, n_tags]``
arrays) ends with exactly the counts of the old path (the coordinator looks every raw
sample up), on the same real planner samples and the shipped roadmap (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest

from folifarm.coordinator.foliated_repmap import FoliatedRepMap
from folifarm.coordinator.roadmap import load_default_roadmap
from folifarm.shared.components import N_TAGS, ComponentModel
from folifarm.shared.messages import FeedbackBatch
from folifarm.shared.motion_job import MotionJob
from folifarm.shared.robot import load_panda
from folifarm.shared.tags import SampleTag
from folifarm.workers.job_planner import JobPlanners
from folifarm.workers.sample_log import SampleLog
from folifarm.workers.streamer import Streamer


@pytest.fixture(scope="module")
def planned(built_problems):
    """(problem, job, result): a constrained grasp-manifold job of ``simple`` with the
    roadmap's Gaussians, planned for 0.5 s (thousands of samples, every kind of tag)."""
    p = built_problems("simple")
    roadmap = load_default_roadmap()
    g = p.intersections[[i for i, it in enumerate(p.intersections)
                         if it.placement == p.start.manifold][0]].grasp
    its = [it for it in p.intersections if it.grasp == g]
    comps = roadmap.components
    pick = roadmap.lookup(np.array([its[0].q_grasp, its[1].q_grasp]))
    job = MotionJob("eq", p.cache_key, g, its[0].q_grasp, its[1].q_grasp,
                    comps.means[pick], comps.covariance_cholesky()[pick], 0.8, 0.5, 3)
    res = JobPlanners(load_panda(p.finger_opening)).plan(p.cache_key, p, job)
    assert res.n_samples > 500
    return p, roadmap, job, res


def test_worker_counts_equal_the_coordinator_lookup(planned) -> None:
    p, roadmap, job, res = planned
    old = FoliatedRepMap(p, roadmap)
    new = FoliatedRepMap(p, roadmap)
    # old path: raw batches looked up on the coordinator
    for s in range(0, res.n_samples, 777):
        old.add_feedback(job.manifold, res.samples[s:s + 777], res.tags[s:s + 777])
    # new path: the model as a worker receives it, batches classified by the streamer
    model = ComponentModel.decode(roadmap.components.model.encode())
    sent: list[FeedbackBatch] = []
    streamer = Streamer(lambda b: sent.append(FeedbackBatch.decode(b.encode())), job, "w",
                        SampleLog(7), 0.1, 500, model)
    streamer.finish(res)
    assert len(sent) > 1 and all(len(b.tags) == 0 for b in sent)
    for b in sent:
        new.add_tag_counts(job.manifold, b.counts)
    np.testing.assert_array_equal(streamer.total, sum(b.counts for b in sent))
    f, t = job.manifold.foliation, job.manifold.coparam
    for name in ("c_valid", "c_obj", "c_const"):
        np.testing.assert_array_equal(getattr(new, name)[f][t], getattr(old, name)[f][t])
    np.testing.assert_array_equal(new.c_robot, old.c_robot)
    assert new.total_counts() == old.total_counts()
    assert sum(old.total_counts().values()) == res.n_samples
    # more than one tag occurs, so the columns are really checked
    assert sum(v > 0 for v in old.total_counts().values()) >= 2


def test_the_shared_lookup_is_the_roadmap_lookup(planned) -> None:
    _, roadmap, _, res = planned
    model = ComponentModel.decode(roadmap.components.model.encode())
    np.testing.assert_array_equal(model.lookup(res.samples), roadmap.lookup(res.samples))


def test_add_tag_counts_refuses_a_wrong_shape(planned) -> None:
    from folifarm.coordinator.foliated_repmap import RepMapError

    p, roadmap, job, _ = planned
    rm = FoliatedRepMap(p, roadmap)
    with pytest.raises(RepMapError, match="tag counts"):
        rm.add_tag_counts(job.manifold, np.zeros((3, N_TAGS), np.int64))
    bad = np.zeros((roadmap.n_components, N_TAGS), np.int64)
    bad[0, SampleTag.VALID] = -1
    with pytest.raises(RepMapError, match="negative"):
        rm.add_tag_counts(job.manifold, bad)
