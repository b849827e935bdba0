#!/usr/bin/env python3
"""Times the EM iteration of two optinf binaries side by side (issue 16): `optinf fit` of the
pendulum imitation model (experiments/pendulum-imitation.json's model, 3 options) on the same saved
5- and 50-episode demonstration files, with a fixed number of EM iterations (tolerance 0), the two
binaries run interleaved, repetition by repetition, so that both see the same machine load.

The time of one EM iteration is (median time with N iterations − median time with 0 iterations) / N:
the difference removes start-up, loading and the k-means initialisation. The script also prints the
final log-likelihood each binary reports (the saved model's `fitted.log_likelihood`), so that a faster
binary can be checked to compute the same fit.

Usage: scripts/bench_em_fit.py OLD_BINARY NEW_BINARY [--iterations 30] [--reps 7] [--out DIR]
Prints one human line and one `JSON {...}` line per (binary, episodes), then the ratios old/new.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(binary, spec, data, out):
    cmd = [binary, "--threads", "1", "fit", "--spec", spec, "--data", data, "--out", out,
           "--force", "--seed", "0", "--quiet"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def final_log_likelihood(out):
    """The final log-likelihood of the fit, from the saved model's `fitted` record."""
    with open(out) as f:
        return json.load(f)["fitted"]["log_likelihood"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench-em-fit"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(ROOT, "experiments", "pendulum-imitation.json")) as f:
        model = json.load(f)["model"]
    specs = {}
    for it in (0, a.iterations):
        spec = dict(model, em={"iterations": it, "tolerance": 0.0})
        specs[it] = os.path.join(a.out, f"spec_{it}.json")
        with open(specs[it], "w") as f:
            json.dump(spec, f)
    binaries = {"old": a.old, "new": a.new}
    results = {}
    for episodes in (5, 50):
        data = os.path.join(a.out, f"demos_{episodes}.json")
        subprocess.run([a.old, "demos", "--env", "pendulum", "--episodes", str(episodes), "--seed", "0",
                        "--out", data, "--force"], check=True, capture_output=True)
        times = {(b, it): [] for b in binaries for it in specs}
        for _ in range(a.reps):
            for it, spec_path in specs.items():
                for b, exe in binaries.items():
                    out = os.path.join(a.out, f"model_{b}.json")
                    times[(b, it)].append(run(exe, spec_path, data, out))
        for b, exe in binaries.items():
            per = (statistics.median(times[(b, a.iterations)]) - statistics.median(times[(b, 0)])) / a.iterations
            best = (min(times[(b, a.iterations)]) - min(times[(b, 0)])) / a.iterations
            out = os.path.join(a.out, f"model_{b}.json")
            run(exe, specs[a.iterations], data, out)
            ll = final_log_likelihood(out)
            results[(b, episodes)] = per
            name = f"em_fit_iteration/pendulum/{episodes}/{b}"
            print(f"{name}: {per * 1e3:.3f} ms per EM iteration (from minima {best * 1e3:.3f}); "
                  f"{a.iterations} iterations, {a.reps} interleaved reps; final log-likelihood {ll!r}")
            print("JSON " + json.dumps({"name": name, "median_s": per, "min_s": best, "reps": a.reps,
                                        "iterations": a.iterations, "binary": exe,
                                        "log_likelihood": ll}))
        print(f"ratio old/new, {episodes} episodes: {results[('old', episodes)] / results[('new', episodes)]:.2f}x")
        sys.stdout.flush()


if __name__ == "__main__":
    sys.exit(main())
