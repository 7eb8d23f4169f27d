"""Compare `folifarm bench mbm` reports on the same requests (issue 24 target).

python compare.py REF.json NEW.json [OTHER.json LABEL] UPTIME_LOG T0 T1 > comparison.md

REF's runs are restricted to NEW's scenarios and requests; statistics as the bench computes
them (folifarm.bench.mbm._stats: median/p90 over attempted requests, an unsolved one at its
time, a refused one at 0 s). Per request: solved in both with the same path length (1e-6 rad)
says the seeded planner took the same path.
"""
import json
import statistics
import sys
from pathlib import Path

from scipy.stats import wilcoxon

from folifarm.bench.mbm import MbmRun, _stats


def runs_of(report, scenarios, requests, planners):
    return [MbmRun(**r) for r in report["runs"]
            if r["scenario"] in scenarios and r["request"] in requests and r["planner"] in planners]


def f(x, nd=3):
    return "–" if x is None else f"{x:.{nd}f}"


def main(ref_path, new_path, *rest, title=None, then="then", now="now"):
    extra = None
    if len(rest) == 5:
        extra = (rest[0], rest[1])
        rest = rest[2:]
    uptime_log, t0, t1 = rest
    ref, new = json.loads(Path(ref_path).read_text()), json.loads(Path(new_path).read_text())
    scen, reqs = new["scenarios"], set(new["requests"])
    planners = [p for p in new["planners"] if p in ref["planners"]]
    sets = [(then, ref, ref_path), (now, new, new_path)]
    if extra:
        sets.append((extra[1], json.loads(Path(extra[0]).read_text()), extra[0]))
    R = {lab: runs_of(rep, scen, reqs, planners) for lab, rep, _ in sets}
    w = []
    p = w.append
    p(title or "# Issue 24: `bench mbm` requests 1–10 × 7 scenarios against "
      "`benchmarks/mbm/mbm-1-50.json`\n")
    for lab, rep, path in sets:
        p(f"- {lab}: `{path}`, commit `{rep['commit']}`, {rep['machine']}, time limit "
          f"{rep['time_limit']} s, seed {rep['seed']}, broadphase {rep['broadphase']}, "
          f"clearance {rep['clearance']}; MPLib: "
          f"{'run' if rep['mplib'].get('available') else rep['mplib'].get('reason')}; "
          f"whole run {rep['wall_seconds']:.0f} s (all its requests)")
    p(f"- requests {min(reqs)}–{max(reqs)} of {', '.join(scen)}; refused now: "
      + (", ".join(f"{r['scenario']} {r['request']}" for r in new["refused"]) or "none"))
    p("- medians and p90s over attempted requests (an unsolved one at its time, about the 10 s "
      "limit; a refused one at 0 s), as the bench computes them; `same path`: requests solved "
      "in both with the same path length to 1e-6 rad (the seeded planner took the same path); "
      "p: two-sided Wilcoxon signed-rank test of the paired per-request times (requests "
      "where the planner ran in both)\n")
    labs = [s[0] for s in sets]
    hdr = "| scenario | planner | " + " | ".join(
        f"{c} {l}" for c in ("solved", "dense-valid", "median s", "p90 s") for l in labs)
    hdr += " | same path | p (paired times) |"
    p(hdr)
    p("|" + "---|" * (2 + 4 * len(labs) + 2))
    for sc in list(scen) + ["**total**"]:
        for pl in planners:
            st = {}
            for l in labs:
                rr = [r for r in R[l]
                      if r.planner == pl and (sc == "**total**" or r.scenario == sc)]
                st[l] = (_stats(rr), {(r.scenario, r.request): r for r in rr})
            a, b = st[then][1], st[now][1]
            both = [k for k in a if k in b and a[k].solved and b[k].solved]
            same = sum(abs(a[k].path_length - b[k].path_length) < 1e-6 for k in both)
            paired = [k for k in a if k in b and not a[k].refused]
            try:
                pw = wilcoxon([a[k].seconds for k in paired], [b[k].seconds for k in paired]).pvalue
                pw = None if pw != pw else pw
            except ValueError:
                pw = None
            cells = []
            for key in ("solved", "dense_valid"):
                cells += [f"{st[l][0][key]}/{st[l][0]['attempted']}" if key == "solved"
                          else str(st[l][0][key]) for l in labs]
            for key in ("median_seconds", "p90_seconds"):
                cells += [f(st[l][0][key]) for l in labs]
            p(f"| {sc} | {pl} | " + " | ".join(cells) + f" | {same}/{len(both)} | "
              f"{'–' if pw is None else f'{pw:.2g}'} |")
    # flips
    p(f"\n### Requests whose outcome changed ({then} → {now})\n")
    a = {(r.planner, r.scenario, r.request): r for r in R[then]}
    flips = [(k, a[k].solved, r.solved) for r in R[now]
             for k in [(r.planner, r.scenario, r.request)] if k in a and a[k].solved != r.solved]
    invalid = [(r.planner, r.scenario, r.request) for r in R[now] if r.solved and not r.dense_valid]
    p("none" if not flips else "\n".join(f"- {k[0]} {k[1]} {k[2]}: solved {then} {s0}, {now} {s1}"
                                         for k, s0, s1 in flips))
    p(f"\nPaths solved now that fail the dense re-check: {len(invalid)}"
      + (": " + ", ".join(map(str, invalid)) if invalid else ""))
    # load
    samples = []
    for line in (Path(uptime_log).read_text().splitlines() if uptime_log != "-" else []):
        ts, l1, l5, l15 = line.split()[:4]
        if t0[:16] <= ts[:16] <= t1[:16]:
            samples.append((ts, float(l1), float(l5), float(l15)))
    p(f"\n### Machine load during the {now} run\n")
    if samples and uptime_log != "-":
        one = [s[1] for s in samples]
        p(f"`/proc/loadavg` every 60 s, {t0} to {t1} ({len(samples)} samples): 1-min load median "
          f"{statistics.median(one):.2f}, min {min(one):.2f}, max {max(one):.2f} on 2 cores "
          "(the bench "
          "itself is one process under `nice -n 10`, as the reference run was). The reference ran "
          "at load 5–8 (its README). Times are noisy; solved and dense-valid counts and identical "
          "paths matter most.\n")
        p("| time (UTC) | load 1 / 5 / 15 min |")
        p("|---|---|")
        for s in samples:
            p(f"| {s[0]} | {s[1]:.2f} / {s[2]:.2f} / {s[3]:.2f} |")
    print("\n".join(w))


if __name__ == "__main__":
    args = [x for x in sys.argv[1:] if not x.startswith("--")]
    kw = dict(x[2:].split("=", 1) for x in sys.argv[1:] if x.startswith("--"))
    main(*args, **kw)
