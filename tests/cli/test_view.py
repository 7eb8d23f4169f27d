"""``folifarm view``: the page opens in headless Chromium, draws, lists tasks, stays offline.

Needs Debian's ``chromium`` (``.ci/run`` installs it where missing); skipped with the reason
only where no browser is installed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg

from folifarm.cli import main
from folifarm.viewer.browser import find_browser, page_requests, run_headless

pytestmark = pytest.mark.skipif(
    find_browser() is None,
    reason="no Chromium browser installed (apt-get install -y chromium; .ci/run tries it)")


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory, built_problems) -> Path:
    """A seeded plan of ``simple``, solved in a child process (leaves the test process's
    planner state as it was)."""
    built_problems("simple")
    path = tmp_path_factory.mktemp("view") / "simple.json"
    subprocess.run([sys.executable, "-m", "folifarm.cli", "solve", "simple", "--local",
                    "--seed", "1", "--max-loops", "40", "--out", str(path)], check=True,
                   capture_output=True, timeout=300)
    return path


@pytest.mark.slow
def test_page_draws_lists_tasks_and_stays_offline(plan_file: Path, tmp_path: Path) -> None:
    page = tmp_path / "plan.html"
    png = tmp_path / "plan.png"
    # --time 0.1: inside the first transit, the cup standing free (later, while it is
    # held, the hand may hide it from the camera: at 0.4 of one plan 18 orange pixels)
    assert main(["view", str(plan_file), "--out", str(page), "--png", str(png),
                 "--time", "0.1"]) == 0
    assert page.is_file() and page.stat().st_size < 8e6

    # DOM after the scripts ran: the render loop marked the page ready; every task listed.
    net_log = tmp_path / "net.json"
    dom = run_headless(page.resolve().as_uri(), dump_dom=True, net_log=net_log)
    assert 'data-ready="1"' in dom, "the page did not render (WebGL or script error)"
    n_tasks = len(json.loads(plan_file.read_text())["tasks"])
    assert dom.count('<li class="task ') == n_tasks
    assert "current" in dom and "start_placement" in dom
    own = page.resolve().as_uri()
    others = [u for u in page_requests(net_log) if not u.startswith(own)]
    assert others == [], f"the page requested {others}"

    # Screenshot: the canvas (left of the 330 px panel) is not blank.
    img = mpimg.imread(png)[..., :3]
    canvas = img[:, : img.shape[1] - 340]
    assert canvas.std() > 0.05
    colours = np.unique((canvas * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200
    # The cup's orange is drawn somewhere.
    r, g, b = canvas[..., 0], canvas[..., 1], canvas[..., 2]
    assert np.count_nonzero((r > 0.6) & (g < 0.45) & (b < 0.35)) > 50


@pytest.mark.slow
def test_network_check_can_fail(tmp_path: Path) -> None:
    """The request check above sees a request a page makes (a control page, dead port)."""
    page = tmp_path / "leaky.html"
    page.write_text('<html><body><img src="http://127.0.0.1:9/x.png"></body></html>')
    net_log = tmp_path / "net.json"
    run_headless(page.resolve().as_uri(), dump_dom=True, net_log=net_log, budget_ms=1000)
    assert "http://127.0.0.1:9/x.png" in page_requests(net_log)


def test_view_bad_input(tmp_path: Path, capsys) -> None:
    assert main(["view", str(tmp_path / "none.json"), "--out", str(tmp_path / "x.html")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "none.json")]) == 2
    assert "nothing to do" in capsys.readouterr().err
