"""``folifarm view PLAN.json``: an offline browser page (and a still image) of a plan."""

from __future__ import annotations

import argparse
import functools
import http.server
from pathlib import Path

from folifarm.shared.errors import FolifarmError


def _view(args: argparse.Namespace) -> int:
    from folifarm.plan_problem import problem_for_plan
    from folifarm.shared.plan_file import load_plan
    from folifarm.viewer.data import ViewOptions, finger_opening_of, view_data
    from folifarm.viewer.page import write_page

    if args.out is None and args.png is None and not args.serve:
        raise FolifarmError("nothing to do: give --out PAGE.html, --png FILE.png or --serve")
    if not args.fps > 0:
        raise FolifarmError("--fps must be positive")
    if not 0.0 <= args.time <= 1.0:
        raise FolifarmError("--time must be a fraction of the plan in [0, 1]")
    plan = load_plan(args.plan)
    problem = problem_for_plan(plan, args.problem)
    data = view_data(plan, problem.scene, ViewOptions(fps=args.fps),
                     finger_opening=finger_opening_of(plan, None, problem.robot),
                     robot=problem.robot)
    page = Path(args.out) if args.out is not None else None
    if page is None:
        import tempfile

        page = Path(tempfile.mkdtemp(prefix="folifarm-view-")) / "plan.html"
    page = write_page(data, page)
    if args.out is not None:
        size = page.stat().st_size / 1e6
        print(f"viewer page written to {page} ({size:.1f} MB); open it in a browser "
              f"(file://{page.resolve()})")
    if args.png is not None:
        from folifarm.viewer.browser import run_headless

        run_headless(f"{page.resolve().as_uri()}?still&t={args.time}", screenshot=args.png,
                     size=(args.width, args.height))
        print(f"still image written to {args.png} (headless Chromium)")
    if args.serve:
        handler = functools.partial(http.server.SimpleHTTPRequestHandler,
                                    directory=str(page.parent))
        with http.server.ThreadingHTTPServer(("127.0.0.1", args.port), handler) as httpd:
            print(f"serving http://127.0.0.1:{httpd.server_address[1]}/{page.name} "
                  "(Ctrl-C stops)", flush=True)
            httpd.serve_forever()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view", help="an offline browser viewer (three.js) of a plan, and still images",
        description="Write one self-contained HTML page that animates the plan: the scene, the "
        "problem's robot (its URDF's own meshes) and the cup, with play/pause, a time slider "
        "and the task list (foliation, co-parameter) highlighted as it plays. The page makes "
        "no network request. --png takes a still with headless Chromium (Debian package "
        "`chromium`).")
    p.add_argument("plan", metavar="PLAN.json", help="a plan written by `folifarm solve --out`")
    p.add_argument("--out", metavar="PAGE.html", default=None,
                   help="write the page here (a path without .html is a folder: index.html)")
    p.add_argument("--png", metavar="FILE.png", default=None, help="write a still image here")
    p.add_argument("--time", type=float, default=0.5,
                   help="where in the plan the still is taken, fraction 0..1 (default 0.5)")
    p.add_argument("--width", type=int, default=1280, help="still width in px (default 1280)")
    p.add_argument("--height", type=int, default=760, help="still height in px (default 760)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="animation frames per second of plan time (default 30)")
    p.add_argument("--serve", action="store_true",
                   help="serve the page on 127.0.0.1 until interrupted")
    p.add_argument("--port", type=int, default=0, help="port for --serve (default: any free)")
    p.add_argument("--problem", default=None,
                   help="problem name or file (default: the one the plan carries, else the "
                   "shipped problem it names)")
    p.set_defaults(func=_view)
