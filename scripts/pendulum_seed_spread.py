#!/usr/bin/env python3
"""Reads run folders of the pendulum by RL (issue 19, item 2: "what distinguishes a seed that
stays in a local optimum?") and prints, per job (variant, seed), from its record in jobs/:

* the final evaluation's success rate;
* the largest share of the training steps spent in one option at iterations 10, 20, 40 and the
  last (a run that collapses onto one option shows a share near 1 early);
* the mean training return over iterations 16-20, 36-40 and the last five;
* the standard deviation of each option's sub-policy at the end, in Nm, most used option first;
* the choice of the restarts of the initialisation, when the job had them.

Then, over all jobs given, the success of the jobs split by whether one option held at least
--collapse (default 0.9) of the steps at iteration 20.

Usage: scripts/pendulum_seed_spread.py RUN_FOLDER [RUN_FOLDER ...] [--collapse 0.9] [--json]
"""
import argparse
import glob
import json
import math
import os


def sub_policy_stds(model):
    """The std of each option's one-dimensional linear-Gaussian sub-policy (None if not one)."""
    out = []
    for sp in model.get("sub_policy", []):
        cov = sp.get("cov")
        out.append(math.sqrt(cov[0][0]) if cov else None)
    return out


def window(iterations, last, width=5):
    rows = [r for r in iterations if last - width < r["iteration"] <= last]
    if not rows:
        return float("nan")
    return sum(r["training"]["average_return"] for r in rows) / len(rows)


def job_row(record):
    its = record["iterations"]
    by = {r["iteration"]: r for r in its}
    last = its[-1]["iteration"]

    def share(i):
        r = by.get(i)
        return max(r["training"]["option_usage"]) if r else float("nan")

    usage = its[-1]["training"]["option_usage"]
    stds = sub_policy_stds(record["model"])
    order = sorted(range(len(usage)), key=lambda o: -usage[o])
    restarts = record.get("restarts")
    return {
        "variant": record["variant"],
        "seed": record["seed"],
        "success": record["evaluation"].get("success_rate"),
        "share": {str(i): share(i) for i in (10, 20, 40, last)},
        "return": {
            "16-20": window(its, 20),
            "36-40": window(its, 40),
            "last 5": window(its, last),
        },
        "stds_by_use": [stds[o] if o < len(stds) else None for o in order],
        "restarts": restarts,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--collapse", type=float, default=0.9)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for run in args.runs:
        for path in sorted(glob.glob(os.path.join(run, "jobs", "*", "seed-*.json"))):
            with open(path) as f:
                rows.append(job_row(json.load(f)))
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print("| variant | seed | success | top share @10 / 20 / 40 / last | return @16-20 / 36-40 / last 5 | std by use (Nm) "
          "| restarts (scores, chosen) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        sh = " / ".join(f"{v:.2f}" for v in r["share"].values())
        ret = " / ".join(f"{v:.0f}" for v in r["return"].values())
        std = " ".join("–" if s is None else f"{s:.3g}" for s in r["stds_by_use"])
        rs = r["restarts"]
        rtxt = "–" if not rs else " ".join(f"{s:.0f}" for s in rs["scores"]) + f", {rs['chosen']}"
        succ = "–" if r["success"] is None else f"{r['success']:.2f}"
        print(f"| {r['variant']} | {r['seed']} | {succ} | {sh} | {ret} | {std} | {rtxt} |")
    collapsed = [r for r in rows if r["share"]["20"] >= args.collapse]
    spread = [r for r in rows if r["share"]["20"] < args.collapse]
    for name, group in (("collapsed at 20", collapsed), ("not collapsed at 20", spread)):
        ok = [r["success"] for r in group if r["success"] is not None]
        mean = sum(ok) / len(ok) if ok else float("nan")
        print(f"\n{name} (top share >= {args.collapse} at iteration 20)" if name.startswith("c")
              else f"\n{name}", end="")
        print(f": {len(group)} jobs, mean success {mean:.2f}, "
              f"{sum(1 for s in ok if s >= 0.5)} of {len(ok)} at >= 50 %")


if __name__ == "__main__":
    main()
