"""``folifarm validate PLAN.json``: execute a plan under physics (SAPIEN) and check it."""

from __future__ import annotations

import argparse
import json
import sys

from folifarm.commands.zenoh_args import add_zenoh_arguments
from folifarm.shared.errors import FolifarmError


def _limits(args: argparse.Namespace):
    from folifarm.shared.validation import ValidationLimits

    for name in ("tilt_margin", "max_final_error", "max_tracking_error", "max_grasp_offset"):
        if not getattr(args, name) > 0:
            raise FolifarmError(f"--{name.replace('_', '-')} must be positive")
    for name in ("velocity_scale", "acceleration_scale"):
        if not 0 < getattr(args, name) <= 1:
            raise FolifarmError(f"--{name.replace('_', '-')} must be in (0, 1]")
    return ValidationLimits(args.tilt_margin, args.max_final_error, args.max_tracking_error,
                            args.max_grasp_offset, args.velocity_scale, args.acceleration_scale)


def _on_farm(args: argparse.Namespace, plan_path: str, problem, limits):
    """The report of a check on one of the farm's workers (``--connect``)."""
    from pathlib import Path

    from folifarm.client import FarmClient
    from folifarm.commands.zenoh_args import flags_from_args
    from folifarm.validation_client import FarmValidator, PlanCheck

    with FarmClient.connect(flags=flags_from_args(args)) as client:
        def workers() -> list[str]:
            return [w.worker_id for w in client.status().alive_workers]

        validator = FarmValidator(client.session, client.keys, workers, timeout=args.timeout)
        reply = validator.check(PlanCheck(Path(plan_path).read_bytes(), problem,
                                          limits=limits, label=plan_path))
    from folifarm.shared.zenoh_config import session_user

    if session_user(flags_from_args(args)) is None:  # issue 26: say what it is worth
        print(f"folifarm: note: the report comes from worker {reply.worker_id} of a plain "
              "farm: unauthenticated (any program on the farm's network could have served "
              "it; a secure farm binds each worker id to its own credential)",
              file=sys.stderr)
        return reply.report, f"worker {reply.worker_id}, unauthenticated"
    return reply.report, f"worker {reply.worker_id}"


def _validate(args: argparse.Namespace) -> int:
    from folifarm.plan_problem import problem_for_plan
    from folifarm.shared.plan_file import load_plan

    limits = _limits(args)
    if not args.timeout > 0:
        raise FolifarmError("--timeout must be a positive number of seconds")
    plan = load_plan(args.plan)
    problem = problem_for_plan(plan, args.problem, seed=args.problem_seed,
                               progress=not args.json)
    if args.connect or args.zenoh_config:
        report, where = _on_farm(args, args.plan, problem, limits)
    else:
        from folifarm.workers.sim.execute import ExecutionOptions, execute_plan

        report = execute_plan(problem, plan, ExecutionOptions.from_limits(limits))
        where = "here"
    if args.json:
        print(json.dumps(report.to_json_dict()))
    else:
        verdict = "executes" if report.executed else "FAILS"
        print(f"{args.plan}: {verdict} under physics ({problem.name}, {len(plan.steps)} tasks, "
              f"{report.trajectory_seconds:.2f} s of trajectory, {report.wall_seconds:.2f} s "
              f"wall, {where})")
        print(f"  max tracking error   {report.max_tracking_error_rad:.4f} rad")
        print(f"  max cup tilt (held)  {report.max_object_tilt_deg:.2f} deg")
        print(f"  final cup error      {report.object_final_position_error_m * 100:.2f} cm")
        print(f"  grasp offset         {report.max_grasp_offset_m * 100:.2f} cm")
        print(f"  unexpected contacts  {len(report.unexpected_contacts)}")
        for f in report.failures:
            print(f"  FAILED {f.check.value}: {f.message}")
    return 0 if report.executed else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate", help="execute a plan under physics (SAPIEN, CPU) and check it",
        description="Rebuild the plan's scene and robot in SAPIEN (the problem's robot: its "
        "URDF, SRDF and gripper), time every task's path with TOPP-RA under the robot's "
        "velocity/acceleration limits, track it with joint drives and gravity compensation "
        "(locked joints held), hold the cup during grasp tasks, and check the tracking error, "
        "the held cup's tilt, its final distance from the goal placement and contacts with the "
        "environment. Exit code 0 when the plan executes within the tolerances, 1 when a check "
        "fails (the failure names the field, task and time), 2 on bad input. With --connect "
        "the check runs on one of the farm's workers (the plan and its problem are sent; the "
        "report is the same; 3: no worker answered).")
    p.add_argument("plan", metavar="PLAN.json", help="a plan written by `folifarm solve --out`")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--problem", default=None,
                   help="problem name or file (default: the one the plan carries, else the "
                   "shipped problem it names)")
    p.add_argument("--problem-seed", type=int, default=None,
                   help="problem construction seed (default: the plan's, else 0)")
    p.add_argument("--tilt-margin", type=float, default=2.0, metavar="DEG",
                   help="allowed tilt beyond the plan's tolerance while held (default 2 deg)")
    p.add_argument("--max-final-error", type=float, default=0.02, metavar="M",
                   help="cup's final distance from the goal placement (default 0.02 m)")
    p.add_argument("--max-tracking-error", type=float, default=0.05, metavar="RAD",
                   help="largest joint tracking error (default 0.05 rad)")
    p.add_argument("--max-grasp-offset", type=float, default=0.02, metavar="M",
                   help="cup's distance from the planned grasp when grasped (default 0.02 m)")
    p.add_argument("--velocity-scale", type=float, default=1.0,
                   help="fraction of the robot's joint velocity limits (default 1)")
    p.add_argument("--acceleration-scale", type=float, default=1.0,
                   help="fraction of the robot's joint acceleration limits (default 1)")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S",
                   help="with --connect: seconds to wait for a worker's report (default 600)")
    add_zenoh_arguments(p)
    p.set_defaults(func=_validate)
