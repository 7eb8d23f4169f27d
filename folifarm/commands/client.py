"""``folifarm client solve|status``: talk to a running farm."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from folifarm.commands.zenoh_args import add_zenoh_arguments, flags_from_args
from folifarm.shared.errors import FolifarmError


def _client(args: argparse.Namespace):
    from folifarm.client import FarmClient

    return FarmClient.connect(flags=flags_from_args(args))


def _positive(text: str) -> float:
    v = float(text)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError("must be a positive number of seconds")
    return v


def _solve(args: argparse.Namespace) -> int:
    from folifarm.coordinator.construction import shipped_problems

    problem: object = args.problem
    if args.problem not in shipped_problems():
        path = Path(args.problem)
        if not path.is_file():
            raise FolifarmError(f"{args.problem!r} is neither a shipped problem "
                                f"({', '.join(shipped_problems())}) nor a file")
        from folifarm.coordinator.construction import load_problem

        problem = load_problem(str(path), progress=not args.json)  # sent in full
    from folifarm.commands.solve import FLAGS
    from folifarm.shared.errors import OptionError

    with _client(args) as client:
        try:
            plan = client.solve(problem, planner=args.planner, max_loops=args.max_loops,
                                time_limit=args.time_limit, rho=args.rho, seed=args.seed,
                                timeout=args.timeout, wall_limit=args.solve_time_limit,
                                speculative=args.speculative)
        except OptionError as exc:
            raise FolifarmError(f"{FLAGS.get(exc.field, exc.field)} {exc.message}") from None
    if args.out:
        Path(args.out).write_text(json.dumps(plan.to_json_dict()))
    if args.json:
        print(json.dumps(plan.summary()))
    else:
        verdict = "solved" if plan.success else f"not solved ({plan.status.value})"
        print(f"{plan.problem} with {plan.planner} on the farm: {verdict} after "
              f"{plan.loops} loops in {plan.wall_seconds:.4g} s of planning "
              f"({plan.total_seconds:.4g} s on the farm), path length "
              f"{plan.path_length:.4f} rad" + (f"; {plan.message}" if plan.message else ""))
    return 0 if plan.success else 1


def _status(args: argparse.Namespace) -> int:
    with _client(args) as client:
        st = client.status(timeout=args.timeout)
    if args.json:
        print(json.dumps(st.to_wire()))
        return 0
    print(f"coordinator {st.coordinator_id}: {len(st.alive_workers)} of {len(st.workers)} "
          f"workers alive, queue {st.queue_length}, running {st.running_jobs}, "
          f"{len(st.problems_in_flight)} problems in flight, {st.jobs_accepted} jobs done, "
          f"{st.requeued} requeued, {st.results_ignored} late results ignored")
    print(f"  feedback: {st.samples_ingested} samples counted, {st.seq_gaps} seq gaps "
          f"(completed from results), {st.batches_late} late and {st.batches_dropped} "
          f"dropped batches, {st.malformed} malformed messages")
    for w in st.workers:
        state = "alive" if w.alive else "gone"
        print(f"  {w.worker_id:<32} {w.host or '?':<16} pid {w.pid or '?':<7} {state:<5} "
              f"{w.jobs_done:>5} jobs  load {w.load:.2f}  {w.current_job or ''}")
    for p in st.problems_in_flight:
        print(f"  problem {p.problem} ({p.planner}) for {p.seconds:.1f} s")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("client", help="submit problems to a running farm or read its status")
    s = p.add_subparsers(dest="client_command", metavar="ACTION")
    s.required = True
    sp = s.add_parser("solve", help="plan a problem on the farm",
                      description="Send a shipped problem by name (or a problem file, built "
                      "here and sent in full: the farm never reads a path you name) to "
                      "<prefix>/plan and print the result. Exit code 0 when solved, 1 when "
                      "not, 2 on bad input or a refusal, 3 when no coordinator answered or "
                      "it went away before answering (with --json: a JSON error object on "
                      "stdout).")
    sp.add_argument("problem", metavar="PROBLEM", help="shipped problem name or problem file")
    sp.add_argument("--planner", default="mtg-repmap", help="task planner (default mtg-repmap)")
    # None: SolveOptions' default (the one place of them)
    sp.add_argument("--max-loops", type=int, default=None, help="task-planner rounds "
                    "(default 100)")
    sp.add_argument("--time-limit", "--task-time-limit", dest="time_limit", type=float,
                    default=None, metavar="SECONDS",
                    help="motion-planning budget of EACH motion task (default 2.0); not a "
                    "limit on the whole solve")
    sp.add_argument("--solve-time-limit", type=_positive, default=None, metavar="SECONDS",
                    help="wall-clock limit of the whole solve on the farm (default: none); "
                    "checked before each round, ends with status time_limit")
    sp.add_argument("--rho", type=float, default=None,
                    help="Gaussian sampling probability (default 0.8)")
    sp.add_argument("--speculative", action=argparse.BooleanOptionalAction, default=None,
                    help="plan with speculative dispatch (beyond the paper: idle workers also "
                    "plan the next-best task sequences) or not (--no-speculative: the "
                    "paper's loop); default: the coordinator's choice (on unless it runs "
                    "with --no-speculative)")
    sp.add_argument("--seed", type=int, default=None,
                    help="seed of the planners (default 0; see `folifarm solve --help`)")
    sp.add_argument("--timeout", type=float, default=3600.0, metavar="SECONDS",
                    help="how long to wait for the plan")
    sp.add_argument("--out", metavar="PLAN.json", default=None, help="write the plan here")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_zenoh_arguments(sp)
    sp.set_defaults(func=_solve)
    st = s.add_parser("status", help="workers, queue and problems in flight")
    st.add_argument("--timeout", type=float, default=5.0, metavar="SECONDS")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    add_zenoh_arguments(st)
    st.set_defaults(func=_status)
