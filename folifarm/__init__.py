"""folifarm: a distributed task-and-motion planner for foliated manipulation problems.

Sub-packages: :mod:`folifarm.shared` (problem model, robot, scene, messages),
:mod:`folifarm.coordinator` (roadmap, task planners, planning loop, dispatch) and
:mod:`folifarm.workers` (collision world, motion planner, worker process).
"""

__version__ = "0.1.0"
