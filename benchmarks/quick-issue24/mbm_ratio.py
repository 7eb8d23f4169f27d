"""Per-request time ratios of paired same-sitting bench mbm runs (code B over code A).

python mbm_ratio.py A1.json,A2.json,... B1.json,B2.json,...   (paired in order: A1 with B1, ...)
Requests solved by both with identical paths only (the same search), per scenario and
planner: geometric mean of B/A over requests and pairs, its 95 % interval (t over the
per-pair log-ratio means), and the sign count.
"""
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats


def main(a, b):
    A = [json.loads(Path(x).read_text()) for x in a.split(",")]
    B = [json.loads(Path(x).read_text()) for x in b.split(",")]
    logs = defaultdict(list)   # (planner, scenario) -> list per pair of log ratios
    for ra, rb in zip(A, B, strict=True):
        ia = {(r["planner"], r["scenario"], r["request"]): r for r in ra["runs"]}
        per = defaultdict(list)
        for r in rb["runs"]:
            o = ia.get((r["planner"], r["scenario"], r["request"]))
            same = o and abs(o["path_length"] - r["path_length"]) < 1e-6
            if same and o["solved"] and r["solved"]:
                lr = math.log(r["seconds"] / o["seconds"])
                per[(r["planner"], r["scenario"])].append(lr)
                per[(r["planner"], "**total**")].append(lr)
        for k, v in per.items():
            logs[k].append(v)
    print("| planner | scenario | requests × pairs | B/A geometric mean | "
          "95 % interval over pairs | B slower in |")
    print("|---|---|---|---|---|---|")
    for k in sorted(logs, key=lambda k: (k[0], k[1] == "**total**", k[1])):
        allv = [x for v in logs[k] for x in v]
        means = [np.mean(v) for v in logs[k]]
        if len(means) > 1:
            h = stats.t.ppf(0.975, len(means) - 1) * np.std(means, ddof=1) / math.sqrt(len(means))
            ci = f"[{math.exp(np.mean(means) - h):.2f}, {math.exp(np.mean(means) + h):.2f}]"
        else:
            ci = "–"
        print(f"| {k[0]} | {k[1]} | {len(allv)} | {math.exp(np.mean(allv)):.3f}x | {ci} | "
              f"{sum(x > 0 for x in allv)}/{len(allv)} |")


if __name__ == "__main__":
    main(*sys.argv[1:3])
