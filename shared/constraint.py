"""The constraint of a grasp manifold (SPEC §1, §4): the held object stays upright.

With the object held at ``X_ToolObject``, its z axis in the world is ``R_WorldTool @ a``,
``a = R_ToolObject[:, 2]``. The *tilt* is the angle between that axis and world z; it must
stay within ``tilt_tolerance`` (rad; roll and pitch bounded, yaw free). For sliding, the
height of the object frame (centre of its base) must stay within ``height_tolerance`` (m)
of ``slide_height`` (world z). The residual used for projection is the 3-row orientation
error ``R_WorldTool a − e_z`` (STACK.md: the 2-row form converges to the flipped hand),
plus one height row when sliding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from folifarm.shared.transforms import inverse

E_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ManifoldConstraint:
    X_ToolObject: NDArray[np.float64]
    tilt_tolerance: float
    slide_height: float | None = None
    height_tolerance: float = 0.0

    @staticmethod
    def for_grasp(X_ObjectHand: NDArray[np.float64], tilt_tolerance: float,
                  slide_height: float | None = None,
                  height_tolerance: float = 0.0) -> ManifoldConstraint:
        return ManifoldConstraint(inverse(np.asarray(X_ObjectHand, float)), float(tilt_tolerance),
                                  None if slide_height is None else float(slide_height),
                                  float(height_tolerance))

    @property
    def axis_in_tool(self) -> NDArray[np.float64]:
        return self.X_ToolObject[:3, 2]

    @property
    def sliding(self) -> bool:
        return self.slide_height is not None

    @property
    def n_rows(self) -> int:
        return 4 if self.sliding else 3

    def object_pose(self, X_WorldTool: NDArray[np.float64]) -> NDArray[np.float64]:
        return X_WorldTool @ self.X_ToolObject

    def tilt(self, X_WorldTool: NDArray[np.float64]) -> float:
        """Angle (rad) between the object's axis and world z."""
        c = float(X_WorldTool[:3, :3] @ self.axis_in_tool @ E_Z)
        return float(np.arccos(np.clip(c, -1.0, 1.0)))

    def height_error(self, X_WorldTool: NDArray[np.float64]) -> float:
        if self.slide_height is None:
            return 0.0
        return float(self.object_pose(X_WorldTool)[2, 3] - self.slide_height)

    def residual(self, X_WorldTool: NDArray[np.float64]) -> NDArray[np.float64]:
        """Projection residual (zero on the constraint's centre)."""
        r = X_WorldTool[:3, :3] @ self.axis_in_tool - E_Z
        if self.slide_height is None:
            return r
        return np.append(r, self.height_error(X_WorldTool))

    def satisfied_at(self, X_WorldTool: NDArray[np.float64], slack: float = 1e-9) -> bool:
        """Whether a tool pose satisfies the constraint (within its tolerances)."""
        if self.tilt(X_WorldTool) > self.tilt_tolerance + slack:
            return False
        return abs(self.height_error(X_WorldTool)) <= self.height_tolerance + slack
