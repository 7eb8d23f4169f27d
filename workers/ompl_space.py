"""OMPL's joint space for a robot: a ``RealVectorStateSpace`` bounded by the joint limits
(rad). Shared by the roadmap dataset generator and the OMPL peer of the motion bench."""

from __future__ import annotations

from folifarm.shared.robot import Robot


def joint_space(robot: Robot):
    """``ob.RealVectorStateSpace(dof)`` with the robot's joint limits as bounds."""
    from ompl import base as ob

    space = ob.RealVectorStateSpace(robot.dof)
    bounds = ob.RealVectorBounds(robot.dof)
    for i in range(robot.dof):
        bounds.setLow(i, float(robot.lower[i]))
        bounds.setHigh(i, float(robot.upper[i]))
    space.setBounds(bounds)
    return space
