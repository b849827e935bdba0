#!/usr/bin/env python3
"""The cost of choosing the number of options (issue 20): `optinf fit` of the pendulum imitation
model (experiments/pendulum-imitation-auto.json's model: 4 EM restarts, 30 iterations) on 5
recorded demonstrations, with a fixed K = K_max against each automatic strategy up to K_max.
The runs are interleaved repetition by repetition so that all see the same machine load; the
median wall time of each is printed with its ratio to the single fit at K_max.

Usage: scripts/auto_options_cost.py [--optinf target/release/optinf] [--max 6] [--reps 5]
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--optinf", default=os.path.join(ROOT, "target", "release", "optinf"))
    ap.add_argument("--max", type=int, default=6)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    with open(os.path.join(ROOT, "experiments", "pendulum-imitation-auto.json")) as f:
        spec = json.load(f)
    model = spec["model"]
    variants = {
        f"fixed K = {args.max}": args.max,
        "select, BIC": {"auto": {"max": args.max, "strategy": "select", "criterion": "bic"}},
        "select, held-out (5 folds)": {"auto": {"max": args.max, "strategy": "select", "criterion": "held_out"}},
        "prune_merge": {"auto": {"max": args.max, "strategy": "prune_merge"}},
    }
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "demo.json")
        rec = subprocess.run([args.optinf, "run", os.path.join(ROOT, "experiments", "pendulum-imitation.json"),
                              "--quick", "--out", os.path.join(tmp, "run")], capture_output=True, text=True, check=True)
        del rec
        os.replace(os.path.join(tmp, "run", "data", "seed-0.json"), data)
        specs = {}
        for name, options in variants.items():
            path = os.path.join(tmp, f"{len(specs)}.json")
            with open(path, "w") as f:
                json.dump(dict(model, options=options), f)
            specs[name] = path
        times = {name: [] for name in specs}
        for _ in range(args.reps):
            for name, path in specs.items():
                t0 = time.perf_counter()
                subprocess.run([args.optinf, "--threads", "1", "fit", "--spec", path, "--data", data,
                                "--out", os.path.join(tmp, "m.json"), "--force", "--quiet"], check=True)
                times[name].append(time.perf_counter() - t0)
    base = statistics.median(times[f"fixed K = {args.max}"])
    print(f"| fit (pendulum imitation, 5 demonstrations, 4 restarts, K_max = {args.max}) | median s | × fixed K_max |")
    print("|---|---|---|")
    for name, ts in times.items():
        m = statistics.median(ts)
        print(f"| {name} | {m:.3f} | {m / base:.1f} |")
    print("JSON " + json.dumps({name: statistics.median(ts) for name, ts in times.items()}))


if __name__ == "__main__":
    main()
