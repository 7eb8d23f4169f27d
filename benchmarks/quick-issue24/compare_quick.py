"""Compare two `folifarm bench paper` run folders row by row (issue 24 target).

python compare.py REF_DIR NEW_DIR UPTIME_LOG > NEW_DIR/comparison.md

Rows as in summary.md (plain and experience-first runs of one problem, planner, time limit),
plus the experience second runs. p (times): folifarm.bench.paper_stats.rank_test_p, the
two-sided Mann-Whitney U test bench paper prints for Table I (wall times over all runs, an
unsolved run ranked slowest). p (success): two-sided Fisher exact test of solved/unsolved.
same path: seeds solved in both runs whose path length agrees to 1e-4 rad.
"""
import json
import math
import statistics
import sys
from pathlib import Path

from scipy.stats import binomtest, fisher_exact

from folifarm.bench.paper_stats import rank_test_p


def load(d):
    lines = Path(d, "runs.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def groups(records):
    out = {}
    for r in records:
        phase = r.get("phase") or ""
        key = (r["problem"], r["planner"], float(r["time_limit"]),
               "second" if phase == "second" else "")
        out.setdefault(key, []).append(r)
    return out


def med(rs):
    v = [float(r["wall_seconds"]) for r in rs if r["success"]]
    return statistics.median(v) if v else None


def med_all(rs):
    return statistics.median(float(r["wall_seconds"]) for r in rs)


def f(x, nd=2):
    return "–" if x is None else f"{x:.{nd}f}"


def main(ref, new, uptime_log):
    a, b = load(ref), load(new)
    ga, gb = groups(a), groups(b)
    bench = json.loads(Path(new, "bench.json").read_text())
    refbench = json.loads(Path(ref, "bench.json").read_text())
    po, qo = refbench["problems"], refbench["planners"]
    keys = sorted((k for k in ga if k in gb),
                  key=lambda k: (k[3], po.index(k[0]) if k[0] in po else 99,
                                 qo.index(k[1]) if k[1] in qo else 99, k[2]))
    lines = []
    w = lines.append
    w("# Issue 24: the Panda's `bench paper --profile quick` against `benchmarks/quick/`\n")
    w(f"- reference: `{ref}`, commit `{refbench['commit']}`, {refbench['machine']}; "
      f"runs {min(r['finished_at'] for r in a)} to {max(r['finished_at'] for r in a)} "
      "(BENCHMARKS.md: nothing else ran)")
    w(f"- this run: `{new}`, commit `{bench['commit']}`, {bench['machine']}; runs "
      f"{min(r['finished_at'] for r in b)} to {max(r['finished_at'] for r in b)}; "
      f"{bench['finished_runs']}/{bench['total_runs']} runs")
    w("- command (the reference's options, from its bench.json): "
      f"`folifarm bench paper --profile quick --no-progress --out {new}`")
    w("- p (times): two-sided Mann–Whitney U of the two runs' wall times over all runs of the row, "
      "an unsolved run ranked slowest (`folifarm.bench.paper_stats.rank_test_p`, the test "
      "`bench paper` prints for Table I); with 5 runs a side nothing is significant below "
      "p ≈ 0.008. p (success): two-sided Fisher exact test of solved/unsolved. "
      "Medians over solved runs (experience rows: over all runs, an unsolved run at its wall time, "
      "as in summary.md). same path: seeds solved in both runs with equal path length (1e-4 rad).")
    w("")
    w("| problem | planner | phase | success then | success now | p (success) | median s then | "
      "median s now | ratio | p (times) | median loops then / now | same path |")
    w("|---|---|---|---|---|---|---|---|---|---|---|---|")
    results = []
    for k in keys:
        ra, rb = ga[k], gb[k]
        sa, sb = sum(r["success"] for r in ra), sum(r["success"] for r in rb)
        ps = float(fisher_exact([[sa, len(ra) - sa], [sb, len(rb) - sb]])[1])
        second = k[3] == "second"
        ma, mb = (med_all(ra), med_all(rb)) if second else (med(ra), med(rb))
        pt = rank_test_p(ra, rb)
        la = statistics.median(r["loops"] for r in ra)
        lb = statistics.median(r["loops"] for r in rb)
        bya = {r["seed"]: r for r in ra}
        same = both = 0
        for r in rb:
            o = bya.get(r["seed"])
            if o and o["success"] and r["success"]:
                both += 1
                same += abs(float(o["path_length"]) - float(r["path_length"])) < 1e-4
        ratio = (mb / ma) if (ma and mb) else None
        results.append((k, sa, sb, ps, ma, mb, pt, ratio))
        pts = "–" if pt is None else (f"**{pt:.3f}**" if pt < 0.05 else f"{pt:.2f}")
        w(f"| {k[0]} | {k[1]} | {'experience 2nd' if second else 'all but 2nd'} | "
          f"{sa}/{len(ra)} | {sb}/{len(rb)} | {ps:.2f} | {f(ma)} | {f(mb)} | "
          f"{'–' if ratio is None else f'{ratio:.2f}x'} | {pts} | {la:g} / {lb:g} | "
          f"{same}/{both} |")
    w("")
    sa = sum(r["success"] for r in a if (r.get("phase") or "") != "second")
    na = sum(1 for r in a if (r.get("phase") or "") != "second")
    sb = sum(r["success"] for r in b if (r.get("phase") or "") != "second")
    nb = sum(1 for r in b if (r.get("phase") or "") != "second")
    w("## All rows together\n")
    w(f"- solved (rows above, first runs): then {sa}/{na}, now {sb}/{nb} "
      f"(Fisher p = {fisher_exact([[sa, na - sa], [sb, nb - sb]])[1]:.2f}); all runs: then "
      f"{sum(r['success'] for r in a)}/{len(a)}, now {sum(r['success'] for r in b)}/{len(b)}")
    pvals = [r[6] for r in results if r[6] is not None]
    w(f"- p (times) below 0.05 in {sum(p < 0.05 for p in pvals)} of {len(pvals)} rows, "
      "below 0.01 in "
      f"{sum(p < 0.01 for p in pvals)} (about {0.05 * len(pvals):.1f} and {0.01 * len(pvals):.2f} "
      "expected by chance when nothing changed)")
    ratios = [r[7] for r in results if r[7] is not None]
    slower = sum(x > 1 for x in ratios)
    faster = sum(x < 1 for x in ratios)
    sign = binomtest(slower, slower + faster).pvalue if slower + faster else 1.0
    w(f"- median now / then over the {len(ratios)} rows with both medians: geometric mean "
      f"{statistics.geometric_mean(ratios):.2f}x, {slower} rows slower and {faster} "
      f"faster (two-sided sign test over rows, p = {sign:.2f})")
    w(f"- runs that hit the 60 s cap: then {sum(r.get('status') == 'time_limit' for r in a)}, "
      f"now {sum(r.get('status') == 'time_limit' for r in b)}; "
      f"plan checks rejected: then {sum(r.get('plan_check') not in ('ok', '', None) for r in a)}, "
      f"now {sum(r.get('plan_check') not in ('ok', '', None) for r in b)}; runs that raised: then "
      f"{sum(bool(r.get('error')) for r in a)}, now {sum(bool(r.get('error')) for r in b)}")
    lr = []
    ia = {(r["problem"], r["planner"], r["seed"], r.get("phase") or ""): r for r in a}
    for r in b:
        o = ia.get((r["problem"], r["planner"], r["seed"], r.get("phase") or ""))
        if o and o["success"] and r["success"] and \
                abs(float(o["path_length"]) - float(r["path_length"])) < 1e-4:
            lr.append(math.log(float(r["wall_seconds"]) / float(o["wall_seconds"])))
    if lr:
        w(f"- runs with the same path in both (the same seed taking the same search; {len(lr)} "
          f"runs): wall time now / then, geometric mean {math.exp(statistics.mean(lr)):.2f}x, "
          f"slower in {sum(x > 0 for x in lr)} of {len(lr)}. This measures how much slower "
          "the same computation ran, that is, the machine's sharing")
    w("")
    w("## Machine load during this run\n")
    t0 = min(r["finished_at"] for r in b)
    t1 = max(r["finished_at"] for r in b)
    samples = []
    for line in Path(uptime_log).read_text().splitlines():
        ts, l1, l5, l15 = line.split()[:4]
        if t0[:16] <= ts[:16] <= t1[:16]:
            samples.append((ts, float(l1), float(l5), float(l15)))
    if samples:
        one = [s[1] for s in samples]
        w(f"`/proc/loadavg` sampled every 60 s ({len(samples)} samples, {samples[0][0]} to "
          f"{samples[-1][0]}): 1-min load median {statistics.median(one):.2f}, min {min(one):.2f}, "
          f"max {max(one):.2f} on 2 cores (the bench itself keeps about 2 busy). Other engineers' "
          "jobs shared the machine, so wall times are noisier than the reference's (idle machine); "
          "success counts and the rank tests matter most.\n")
        w("| time (UTC) | load 1 / 5 / 15 min |")
        w("|---|---|")
        for s in samples[::max(1, len(samples) // 15)]:
            w(f"| {s[0]} | {s[1]:.2f} / {s[2]:.2f} / {s[3]:.2f} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main(*sys.argv[1:4])
