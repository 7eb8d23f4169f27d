"""Headless Chromium for still images of the viewer page (``folifarm view --png``) and tests.

Runs Debian's ``chromium`` (or ``chromium-browser``/``google-chrome``) with no sandbox, no GPU
(WebGL through SwiftShader), a fresh profile, no background networking, every request sent
to a dead loopback proxy, and optionally a NetLog (``--log-net-log``) that records every
request made, so tests can tell the page's own requests (:func:`page_requests`).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from folifarm.shared.errors import FolifarmError

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--hide-scrollbars",
         "--mute-audio", "--no-pings", "--disable-domain-reliability",
         "--disable-client-side-phishing-detection", "--disable-default-apps",
         "--disable-features=NetworkTimeServiceQuerying,OptimizationHints,MediaRouter",
         # Whatever the browser itself still tries (sign-in, time queries) goes to a dead
         # local proxy: nothing leaves the machine.
         "--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=<-loopback>")


def find_browser() -> str | None:
    """Path of a Chromium-family browser on PATH, or ``None``."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def run_headless(url: str, *, screenshot: Path | None = None, dump_dom: bool = False,
                 size: tuple[int, int] = (1280, 760), budget_ms: int = 8000,
                 net_log: Path | None = None, timeout_s: float = 90.0) -> str:
    """Load ``url`` headless; write a PNG screenshot and/or return the DOM after scripts ran
    (``budget_ms`` of virtual time). Raises :class:`FolifarmError` without a browser."""
    browser = find_browser()
    if browser is None:
        raise FolifarmError("no Chromium browser found (install Debian's `chromium`: "
                            "apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="folifarm-chromium-") as profile:
        cmd = [browser, *FLAGS, f"--user-data-dir={profile}",
               f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={budget_ms}"]
        if net_log is not None:
            cmd += [f"--log-net-log={net_log}", "--net-log-capture-mode=Default"]
        if screenshot is not None:
            cmd.append(f"--screenshot={Path(screenshot).resolve()}")
        if dump_dom:
            cmd.append("--dump-dom")
        cmd.append(url)
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise FolifarmError(f"{Path(browser).name} did not finish in {timeout_s:.0f} s"
                                ) from None
    if proc.returncode != 0:
        tail = (proc.stderr or "").strip().splitlines()[-3:]
        raise FolifarmError(f"{Path(browser).name} failed (exit {proc.returncode}): "
                            + " | ".join(tail))
    if screenshot is not None and not Path(screenshot).is_file():
        raise FolifarmError(f"{Path(browser).name} wrote no screenshot")
    return proc.stdout


def page_requests(net_log: Path) -> list[str]:
    """URLs the page itself requested (NetLog ``URL_REQUEST_START_JOB`` events initiated by a
    document; the browser's own background requests have no initiating origin)."""
    import json

    d = json.loads(Path(net_log).read_text())
    start = d["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    out = []
    for e in d.get("events", []):
        p = e.get("params") or {}
        if e.get("type") == start and "url" in p and p.get("initiator") != "not an origin":
            out.append(p["url"])
    return out
