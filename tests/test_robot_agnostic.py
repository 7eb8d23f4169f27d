"""No module may assume the Panda or 7 joints (issue 24): a Panda link or joint name in a
string, or a 7-joint shape, outside the preset registry and the MotionBenchMaker importer
(whose data set is the Panda's) fails this test, naming the file and line."""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("coordinator", "workers", "shared", "folifarm")
ALLOWED = {
    "shared/robot_presets.py",  # the registry
    "shared/moveit_scene.py",  # MotionBenchMaker importer (the Panda's data set)
    "folifarm/bench/mbm.py",
    "folifarm/bench/mplib_peer.py",  # the MotionBenchMaker peer planners
    "folifarm/bench/mplib_worker.py",
}
PANDA_NAME = re.compile(r"panda_(link|joint|hand|finger|leftfinger|rightfinger)")
SEVEN = re.compile(r"\[\s*n\s*,\s*7\s*\]|shape\[1\]\s*[!=]=\s*7|zeros\(7\)|\(7,\)"
                   r"|(dof|nq|nv)\s*[!=]=\s*7|\[:7\]|7-vector")


def _files() -> list[Path]:
    out = []
    for top in SOURCES:
        out += sorted((ROOT / top).rglob("*.py")) + sorted((ROOT / top).rglob("*.js"))
    return [p for p in out if "vendor" not in p.parts
            and str(p.relative_to(ROOT)) not in ALLOWED]


def _strings(path: Path) -> list[tuple[int, str]]:
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".js":
        return [(text.count("\n", 0, m.start()) + 1, m.group(0))
                for m in re.finditer(r"(['\"`])(?:\\.|(?!\1).)*\1", text)]
    return [(t.start[0], t.string) for t in tokenize.generate_tokens(io.StringIO(text).readline)
            if t.type == tokenize.STRING]


def test_no_panda_names_outside_the_registry() -> None:
    hits = [f"{p.relative_to(ROOT)}:{line}: {s[:80]!r}" for p in _files()
            for line, s in _strings(p) if PANDA_NAME.search(s)]
    assert not hits, "Panda link/joint names outside the preset registry:\n" + "\n".join(hits)


def test_no_seven_joint_assumption() -> None:
    hits = [f"{p.relative_to(ROOT)}:{n}: {line.strip()[:80]}" for p in _files()
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if SEVEN.search(line)]
    assert not hits, "7-joint assumptions:\n" + "\n".join(hits)


def test_the_checks_find_what_they_look_for() -> None:
    """The patterns match the things they must catch (a test that cannot fail is a defect)."""
    assert PANDA_NAME.search("panda_hand_tcp") and PANDA_NAME.search("panda_link0")
    assert not PANDA_NAME.search("panda_roadmap.npz")
    for bad in ("path: [n, 7] rad", "if P.shape[1] != 7:", "np.zeros(7)", "robot.dof == 7"):
        assert SEVEN.search(bad), bad
