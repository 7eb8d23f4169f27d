"""Plans in flight, on disk: what ``folifarm coordinator --state DIR`` keeps across a crash.

The honest option of the two the issue allows: a restarted coordinator does **not** resume
interrupted plans (their task planner, roadmap updates and jobs lived in the dead process);
it **reports them failed** to a client that sends the same request again, with the error
code ``interrupted``, once; sending it yet again plans it anew.

A request is identified by its fingerprint, a hash of its payload bytes (a client that
retries sends the same bytes). :meth:`PlanLedger.begin` writes
``DIR/inflight/<fingerprint>.json`` (problem name, planner, start time, coordinator id)
before planning, atomically (write + rename); :meth:`PlanLedger.end` removes it after the
reply. A new ledger on the same ``DIR`` moves the records it finds (plans the previous
process never answered) to ``DIR/interrupted/``; :meth:`PlanLedger.interrupted` pops one.
Thread-safe; files only (no database).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from folifarm.shared.errors import FolifarmError

log = logging.getLogger("folifarm.coordinator")


def fingerprint(payload: bytes) -> str:
    """The id of a plan request: 24 hex digits of the SHA-256 of its payload."""
    return hashlib.sha256(payload).hexdigest()[:24]


@dataclass(frozen=True)
class InterruptedPlan:
    """A plan the previous coordinator process never answered."""

    fingerprint: str
    problem: str
    planner: str
    started_unix: float
    coordinator_id: str


class PlanLedger:
    def __init__(self, directory: str | os.PathLike[str], coordinator_id: str) -> None:
        self.dir = Path(directory)
        self.coordinator_id = coordinator_id
        self._inflight = self.dir / "inflight"
        self._interrupted = self.dir / "interrupted"
        try:
            self._inflight.mkdir(parents=True, exist_ok=True)
            self._interrupted.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise FolifarmError(f"--state {directory}: cannot use it: {exc}") from exc
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        moved = 0
        for f in self._inflight.glob("*.json"):
            f.replace(self._interrupted / f.name)
            moved += 1
        if moved:
            log.warning("%d plan(s) in flight when the previous coordinator stopped: "
                        "reported as interrupted to a client that asks again", moved)

    def begin(self, fp: str, problem: str, planner: str) -> None:
        with self._lock:
            self._counts[fp] = self._counts.get(fp, 0) + 1
            if self._counts[fp] > 1:
                return  # the same request twice at once: one record
            rec = {"problem": problem[:256], "planner": planner[:64],
                   "started_unix": time.time(), "coordinator_id": self.coordinator_id}
            tmp = self._inflight / f".{fp}.tmp"
            tmp.write_text(json.dumps(rec))
            tmp.replace(self._inflight / f"{fp}.json")

    def end(self, fp: str) -> None:
        with self._lock:
            self._counts[fp] -= 1
            if self._counts[fp] == 0:
                del self._counts[fp]
                (self._inflight / f"{fp}.json").unlink(missing_ok=True)

    def interrupted(self, fp: str) -> InterruptedPlan | None:
        """The interrupted plan of this fingerprint, forgotten as it is returned."""
        path = self._interrupted / f"{fp}.json"
        with self._lock:
            try:
                rec = json.loads(path.read_text())
            except (OSError, ValueError):
                return None
            path.unlink(missing_ok=True)
        return InterruptedPlan(fp, str(rec.get("problem", "?")), str(rec.get("planner", "?")),
                               float(rec.get("started_unix", 0.0)),
                               str(rec.get("coordinator_id", "?")))

    def pending(self) -> list[str]:
        """Fingerprints of interrupted plans not yet reported."""
        return sorted(f.stem for f in self._interrupted.glob("*.json"))
