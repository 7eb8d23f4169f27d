"""Same-sitting A/B of bench paper runs: pooled runs of code A's folders against code B's.

python compare_abab.py UPTIME_LOG "A label" A_DIR[,A_DIR...] "B label" B_DIR[,B_DIR...]
"""
import json
import statistics
import sys
from pathlib import Path

from folifarm.bench.paper_stats import failed_task_fraction, rank_test_p


def load(dirs):
    out = []
    for d in dirs.split(","):
        out += [json.loads(x) for x in Path(d, "runs.jsonl").read_text().splitlines() if x.strip()]
    return out


def key(r):
    phase = "experience 2nd" if r.get("phase") == "second" else "all but 2nd"
    return (r["problem"], r["planner"], phase)


def window_load(log, rs):
    t0, t1 = min(r["finished_at"] for r in rs), max(r["finished_at"] for r in rs)
    one = [float(l.split()[1]) for l in Path(log).read_text().splitlines()
           if t0[:16] <= l.split()[0][:16] <= t1[:16]]
    return t0, t1, (statistics.median(one) if one else float("nan"))


def main(log, la, da, lb, db):
    A, B = load(da), load(db)
    ga, gb = {}, {}
    for r in A:
        ga.setdefault(key(r), []).append(r)
    for r in B:
        gb.setdefault(key(r), []).append(r)
    print(f"| problem | planner | runs | success {la} | success {lb} | median s {la} | "
          f"median s {lb} "
          f"| p (times) | median loops {la} / {lb} | failed tasks {la} / {lb} |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    order = ["mtg", "mdp", "mtg-repmap", "mdp-repmap", "mtg-repmap-uniform", "mdp-repmap-uniform"]
    for k in sorted(ga, key=lambda k: (k[2], k[0], order.index(k[1]))):
        if k not in gb:
            continue
        a, b = ga[k], gb[k]
        second = k[2] == "experience 2nd"

        def med(rs, second=second):
            v = [float(r["wall_seconds"]) for r in rs if second or r["success"]]
            return f"{statistics.median(v):.2f}" if v else "–"
        p = rank_test_p(a, b)
        ps = "–" if p is None else (f"**{p:.3f}**" if p < 0.05 else f"{p:.2f}")
        print(f"| {k[0]} | {k[1]}{' (experience 2nd)' if second else ''} | {len(a)} / {len(b)} | "
              f"{sum(r['success'] for r in a)}/{len(a)} | "
              f"{sum(r['success'] for r in b)}/{len(b)} | {med(a)} | {med(b)} | {ps} | "
              f"{statistics.median(r['loops'] for r in a):g} / "
              f"{statistics.median(r['loops'] for r in b):g} | "
              f"{failed_task_fraction(a):.0%} / {failed_task_fraction(b):.0%} |")
    print()
    for lab, dirs in ((la, da), (lb, db)):
        for d in dirs.split(","):
            t0, t1, m = window_load(log, load(d))
            load_text = f"{m:.2f}" if m == m else "not sampled"
            print(f"- {lab} `{Path(d).name}`: runs finished {t0} to {t1}, "
                  f"1-min load median {load_text}")


if __name__ == "__main__":
    main(*sys.argv[1:6])
