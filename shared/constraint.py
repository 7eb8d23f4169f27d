"""The constraint of a grasp manifold (SPEC §1, §4): the held object stays upright.

With the object held at ``X_ToolObject``, its z axis in the world is ``R_WorldTool @ a``,
``a = R_ToolObject[:, 2]``. The *tilt* is the angle between that axis and world z; it must
stay within ``tilt_tolerance`` (rad; roll and pitch bounded). For sliding, the height of
the object frame (centre of its base) must stay within ``height_tolerance`` (m) of
``slide_height`` (world z), and, where ``slide_region`` is set (the support's top face inset
by the object's radius), the object's base centre must stay over it: a sliding object never
leaves its support (before issue 10 nothing said so, and on `crossing` a "slide" swung the
cup round the back of the robot, off the table, past the maze). Yaw is free unless
``yaw_tolerance`` (rad) is set: then the object's *heading* (the world angle of its x axis
``b = R_WorldTool X_ToolObject[:3, 0]`` about world z, from world x) stays within
``yaw_tolerance`` of 0, so the hand keeps its side of the object for the whole slide.
The residual used for projection is the 3-row orientation error ``R_WorldTool a − e_z``
(STACK.md: the 2-row form converges to the flipped hand), plus one height row when sliding,
plus one yaw row ``b_y`` when the heading is bounded (zero at heading 0 and π; the tolerance
check, ``b_x > 0`` and ``|b_y| ≤ tan(yaw_tolerance) b_x``, keeps heading 0 only). The region
is an inequality, checked, not projected: a sample off it is a constraint violation.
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
    yaw_tolerance: float | None = None  # rad; None: the heading is free
    # world (x_lo, x_hi, y_lo, y_hi), m: where the object's base centre may go while sliding
    slide_region: tuple[float, float, float, float] | None = None

    @staticmethod
    def for_grasp(X_ObjectHand: NDArray[np.float64], tilt_tolerance: float,
                  slide_height: float | None = None,
                  height_tolerance: float = 0.0,
                  yaw_tolerance: float | None = None,
                  slide_region: tuple[float, float, float, float] | None = None
                  ) -> ManifoldConstraint:
        region = None if slide_region is None else tuple(float(v) for v in slide_region)
        if region is not None and (len(region) != 4 or not all(np.isfinite(region))
                                   or region[0] > region[1] or region[2] > region[3]):
            raise ValueError(f"slide_region must be finite (x_lo, x_hi, y_lo, y_hi), "
                             f"got {slide_region!r}")
        return ManifoldConstraint(inverse(np.asarray(X_ObjectHand, float)), float(tilt_tolerance),
                                  None if slide_height is None else float(slide_height),
                                  float(height_tolerance),
                                  None if yaw_tolerance is None else float(yaw_tolerance),
                                  region)  # type: ignore[arg-type]

    @property
    def axis_in_tool(self) -> NDArray[np.float64]:
        return self.X_ToolObject[:3, 2]

    @property
    def heading_axis_in_tool(self) -> NDArray[np.float64]:
        """The object's x axis in the tool frame (its world image gives the heading)."""
        return self.X_ToolObject[:3, 0]

    @property
    def sliding(self) -> bool:
        return self.slide_height is not None

    @property
    def yaw_bounded(self) -> bool:
        return self.yaw_tolerance is not None

    @property
    def n_rows(self) -> int:
        return 3 + int(self.sliding) + int(self.yaw_bounded)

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

    def heading(self, X_WorldTool: NDArray[np.float64]) -> float:
        """World heading (rad, about z from world x) of the object's x axis."""
        b = X_WorldTool[:3, :3] @ self.heading_axis_in_tool
        return float(np.arctan2(b[1], b[0]))

    def residual(self, X_WorldTool: NDArray[np.float64]) -> NDArray[np.float64]:
        """Projection residual (zero on the constraint's centre): axis rows, then the
        height row when sliding, then the yaw row ``b_y`` when the heading is bounded."""
        r = X_WorldTool[:3, :3] @ self.axis_in_tool - E_Z
        if self.slide_height is not None:
            r = np.append(r, self.height_error(X_WorldTool))
        if self.yaw_tolerance is not None:
            r = np.append(r, (X_WorldTool[:3, :3] @ self.heading_axis_in_tool)[1])
        return r

    def over_region(self, X_WorldTool: NDArray[np.float64], slack: float = 1e-9) -> bool:
        """Whether the object's base centre lies over ``slide_region`` (always, without)."""
        if self.slide_region is None:
            return True
        x, y = self.object_pose(X_WorldTool)[:2, 3]
        x_lo, x_hi, y_lo, y_hi = self.slide_region
        return x_lo - slack <= x <= x_hi + slack and y_lo - slack <= y <= y_hi + slack

    def satisfied_at(self, X_WorldTool: NDArray[np.float64], slack: float = 1e-9) -> bool:
        """Whether a tool pose satisfies the constraint (within its tolerances)."""
        if self.tilt(X_WorldTool) > self.tilt_tolerance + slack:
            return False
        if not self.over_region(X_WorldTool, slack):
            return False
        if (self.yaw_tolerance is not None
                and abs(self.heading(X_WorldTool)) > self.yaw_tolerance + slack):
            return False
        return abs(self.height_error(X_WorldTool)) <= self.height_tolerance + slack
