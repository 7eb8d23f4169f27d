"""Solve ``simple``, check the plan under physics (SAPIEN), and write its viewer page.

    python examples/validate_and_view.py [OUT_DIR]

The page (``OUT_DIR/plan.html``, default a temporary folder) is self-contained: open it in
any browser.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from folifarm import SolveOptions, solve, validate, view


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    result = solve("simple", options=SolveOptions(seed=1, wall_limit=60.0))
    if not result.success:
        print(f"not solved: {result.status.value} {result.message}")
        return 1
    report = validate(result)  # the plan carries its problem
    print(f"executes under physics: {report.executed} (max tracking error "
          f"{report.max_tracking_error_rad:.4f} rad, final cup error "
          f"{report.object_final_position_error_m * 100:.2f} cm)")
    for failure in report.failures:
        print(f"  FAILED {failure.check.value}: {failure.message}")
    page = view(result, out / "plan.html")
    print(f"viewer page: {page} ({page.stat().st_size / 1e6:.1f} MB)")
    return 0 if report.executed else 1


if __name__ == "__main__":
    sys.exit(main())
