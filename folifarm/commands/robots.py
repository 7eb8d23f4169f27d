"""``folifarm robots [list|show ROBOT]``: the shipped robot presets, and what a robot
description (a preset name, a description file or a problem file) loads to: joints and
limits, gripper, tool frame, home, the files it reads, its digest and whether its
repetition roadmap is built. Composes :mod:`folifarm.shared.robot_description` and
:func:`folifarm.shared.robot.load_robot`; no logic of its own."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("robots", help="list the robot presets or show a description",
                              description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="robots_command", metavar="ACTION")
    sub.required = True
    ls = sub.add_parser("list", help="the shipped presets")
    ls.add_argument("--json", action="store_true", help="print JSON")
    ls.set_defaults(func=_list)
    show = sub.add_parser("show", help="what a preset, description file or problem file's "
                          "robot loads to (checked as a solve would)")
    show.add_argument("robot", help="a preset name (panda, ur5), a robot description file "
                      "(.yaml/.json) or a problem file whose robot to show")
    show.add_argument("--json", action="store_true", help="print JSON")
    show.set_defaults(func=_show)


def _description(arg: str):
    from folifarm.shared.robot_description import _load_file, description_from_dict
    from folifarm.shared.robot_presets import PRESETS, preset

    if arg in PRESETS:
        return preset(arg)
    path = Path(arg)
    raw = _load_file(path, "robot") if path.is_file() else None
    if isinstance(raw, dict) and "foliations" in raw:  # a problem file: its robot
        return description_from_dict(raw.get("robot", "panda"), path.parent)
    return description_from_dict({"file": arg})


def summary(description) -> dict[str, Any]:
    from folifarm.shared.robot import load_robot

    robot = load_robot(description)
    g = description.gripper
    return {
        "name": robot.name, "digest": robot.digest, "preset": description.preset,
        "dof": robot.dof, "joints": robot.joint_names,
        "lower_rad": robot.lower.round(4).tolist(), "upper_rad": robot.upper.round(4).tolist(),
        "velocity_limits": robot.velocity_limits.round(4).tolist(),
        "acceleration_limits": robot.acceleration_limits.round(4).tolist(),
        "locked_joints": dict(robot.fixed_joints), "base_link": robot.base_link,
        "tool_frame": robot.tool_frame, "gripper": g.kind.value, "gripper_links":
            list(g.links), "opening_m": g.opening_m, "home": list(description.home),
        "reach_m": round(robot.reach[1], 4), "urdf": str(description.urdf),
        "srdf": None if description.srdf is None else str(description.srdf),
        "roadmap": _roadmap(description),
    }


def _roadmap(description) -> str | None:
    """The robot's roadmap file when it is built, else ``None``."""
    from folifarm.coordinator.roadmap import roadmap_path_for

    path = roadmap_path_for(description)
    return str(path) if path.is_file() else None


def _list(args: argparse.Namespace) -> int:
    from folifarm.shared.robot_presets import PRESETS, preset

    rows = [summary(preset(n)) for n in PRESETS]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        print(f"{r['name']:8s} {r['dof']} DoF, gripper {r['gripper']} "
              f"({r['opening_m']:g} m), tool frame {r['tool_frame']}, digest {r['digest']}, "
              f"roadmap {'built' if r['roadmap'] else 'not built'}")
    return 0


def _show(args: argparse.Namespace) -> int:
    r = summary(_description(args.robot))
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"{r['name']} ({r['preset'] or 'description'}), digest {r['digest']}")
    print(f"  {r['dof']} arm joints: " + ", ".join(
        f"{j} [{lo:g}, {hi:g}]" for j, lo, hi in zip(r["joints"], r["lower_rad"],
                                                     r["upper_rad"], strict=True)))
    print(f"  gripper {r['gripper']} {r['gripper_links']}, {r['opening_m']:g} m between the "
          f"pads; tool frame {r['tool_frame']}; base link {r['base_link']}")
    print(f"  home {r['home']}; reach {r['reach_m']} m; locked {r['locked_joints'] or 'none'}")
    print(f"  files: {r['urdf']}" + (f", {r['srdf']}" if r["srdf"] else ""))
    print(f"  roadmap: {r['roadmap'] or 'not built (folifarm roadmap build --robot ...)'}")
    return 0
