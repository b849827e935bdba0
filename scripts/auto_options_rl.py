#!/usr/bin/env python3
"""Reads a run folder of experiments/grid-auto-options.json (issue 20: K_max = 20 with pruning
against a fixed K = 8) and prints, per map and variant over the seeds:

* the first iteration whose training episodes average at most 1.25x the optimal steps to goal
  (median and mean over the seeds that reach it, and how many reach it);
* K over the iterations (the length of each iteration's option usage), mean over seeds;
* the final evaluation's steps to goal and the options the final policy uses on at least 1 % of
  its steps (its "active" options).

Usage: scripts/auto_options_rl.py RUN_FOLDER [--json]
"""
import argparse
import glob
import json
import os
import statistics


def load(path):
    with open(path) as f:
        return json.load(f)


def first_within(record, factor=1.25):
    optimal = record["optimal_steps"]
    for it in record["iterations"]:
        if it["training"]["steps_to_goal"] <= factor * optimal:
            return it["iteration"]
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for variant in sorted(os.listdir(os.path.join(args.run, "jobs"))):
        records = [load(p) for p in sorted(glob.glob(os.path.join(args.run, "jobs", variant, "*.json")))]
        if not records:
            continue
        firsts = [first_within(r) for r in records]
        reached = [f for f in firsts if f is not None]
        n_iter = len(records[0]["iterations"])
        marks = [i for i in (1, 10, 25, 50, 75, 100) if i <= n_iter]
        k_at = {i: statistics.mean(len(r["iterations"][i - 1]["training"]["option_usage"]) for r in records) for i in marks}
        active = [sum(1 for u in r["evaluation"]["option_usage"] if u >= 0.01) for r in records]
        rows.append({
            "variant": variant,
            "seeds": len(records),
            "reached": len(reached),
            "first_within_median": statistics.median(reached) if reached else None,
            "first_within_mean": statistics.mean(reached) if reached else None,
            "first_within": firsts,
            "k_at": k_at,
            "final_steps": statistics.mean(r["evaluation"]["steps_to_goal"] for r in records),
            "optimal": records[0]["optimal_steps"],
            "active_final": statistics.mean(active),
        })
    if args.json:
        print(json.dumps(rows))
        return
    print("| variant | seeds reaching 1.25x | first iteration within 1.25x, median (mean) | K at " +
          ", ".join(str(i) for i in rows[0]["k_at"]) + " | final steps (optimal) | active options at the end |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        med = "-" if r["first_within_median"] is None else f"{r['first_within_median']:g} ({r['first_within_mean']:.1f})"
        ks = " / ".join(f"{v:.1f}" for v in r["k_at"].values())
        print(f"| {r['variant']} | {r['reached']}/{r['seeds']} | {med} | {ks} | {r['final_steps']:.1f} ({r['optimal']:.1f}) | "
              f"{r['active_final']:.1f} |")


if __name__ == "__main__":
    main()
