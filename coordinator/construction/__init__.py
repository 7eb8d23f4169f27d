"""Problem construction: problem files → grasps, placements, intersections → Problem."""

from folifarm.coordinator.construction.builder import (
    build_problem,
    load_problem,
    resolve_problem_file,
    shipped_problems,
)

__all__ = ["build_problem", "load_problem", "resolve_problem_file", "shipped_problems"]
