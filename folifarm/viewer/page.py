"""The plan viewer page: one self-contained HTML file (three.js, the data and the app inlined).

The page loads nothing: a Content-Security-Policy of ``default-src 'none'`` (inline scripts
and styles only) makes the browser refuse any request beyond the page itself. three.js r160
(MIT, from the npm registry's ``three`` package: ``build/three.min.js`` and
``examples/jsm/controls/OrbitControls.js``) lives in ``vendor/``; the ES-module
OrbitControls is turned into a classic script over the global ``THREE`` when the page is
written (the step a bundler would do).
"""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path
from typing import Any

_CSP = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
        "img-src data: blob:")

_STYLE = """
html, body { margin: 0; height: 100%; font: 13px/1.35 system-ui, sans-serif; color: #222; }
body { display: flex; }
#view { flex: 1; min-width: 0; position: relative; }
#panel { width: 330px; display: flex; flex-direction: column; border-left: 1px solid #ccd;
         background: #fff; }
#panel h1 { font-size: 15px; margin: 10px 12px 6px; }
#controls { display: flex; gap: 8px; align-items: center; padding: 0 12px 8px; }
#slider { flex: 1; }
#time { font-variant-numeric: tabular-nums; width: 112px; white-space: nowrap; text-align: right; }
#tasks { margin: 0; padding: 0 8px 8px 30px; overflow-y: auto; flex: 1; }
.task { padding: 3px 4px; border-radius: 4px; cursor: pointer; }
.task .kind { display: inline-block; width: 76px; color: #667; font-size: 11px; }
.task .cp { display: block; color: #445; font-size: 11px; }
.task .tt { color: #889; font-size: 11px; }
.task.current { background: #ffe7c7; }
.task.grasp .kind { color: #c0461c; }
button { min-width: 60px; }
"""


def _vendor(name: str) -> str:
    return (resources.files("folifarm.viewer") / "vendor" / name).read_text(encoding="utf-8")


def _classic_orbit_controls() -> str:
    """OrbitControls.js (an ES module importing from 'three') as a classic script."""
    src = _vendor("OrbitControls.js")
    m = re.search(r"import\s*\{([^}]*)\}\s*from\s*'three';", src)
    if m is None:
        raise RuntimeError("unexpected OrbitControls.js layout (no import from 'three')")
    names = ", ".join(n.strip() for n in m.group(1).split(",") if n.strip())
    src = src[:m.start()] + f"const {{ {names} }} = THREE;" + src[m.end():]
    src = src.replace("export { OrbitControls };", "window.OrbitControls = OrbitControls;")
    return "(function () {\n" + src + "\n})();"


def _script(text: str) -> str:
    return "<script>" + text.replace("</script", "<\\/script") + "</script>"


def render_page(data: dict[str, Any]) -> str:
    """The complete HTML page for :func:`folifarm.viewer.data.view_data`'s output."""
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    app = (resources.files("folifarm.viewer") / "app.js").read_text(encoding="utf-8")
    return "\n".join([
        "<!doctype html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
        f"<meta http-equiv=\"Content-Security-Policy\" content=\"{_CSP}\">",
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
        f"<title>folifarm · {data['title']}</title>", f"<style>{_STYLE}</style></head><body>",
        "<div id=\"view\"></div>",
        "<div id=\"panel\"><h1 id=\"title\"></h1><div id=\"controls\">",
        "<button id=\"play\">Play</button>",
        "<input id=\"slider\" type=\"range\" min=\"0\" max=\"1\" step=\"0.01\" value=\"0\">",
        "<span id=\"time\"></span></div><ol id=\"tasks\"></ol></div>",
        _script(_vendor("three.min.js")), _script(_classic_orbit_controls()),
        f"<script id=\"plan-data\" type=\"application/json\">{payload}</script>",
        _script(app), "</body></html>", ""])


def write_page(data: dict[str, Any], out: Path) -> Path:
    """Write the page to ``out`` (a ``.html`` file, or a folder that gets ``index.html``)."""
    out = Path(out)
    if out.suffix.lower() not in (".html", ".htm"):
        out.mkdir(parents=True, exist_ok=True)
        out = out / "index.html"
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_page(data), encoding="utf-8")
    return out
