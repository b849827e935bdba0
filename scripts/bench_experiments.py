#!/usr/bin/env python3
"""Wall time of whole experiments under two optinf binaries (issue 16: "the wall time of
experiments/pendulum-rl.json and experiments/grid-worlds.json"), run interleaved repetition by
repetition so that both see the same machine load, each into a fresh folder with `--threads N`.

The experiments are the checked-in specs with a patch (--patch JSON, merged like a spec's `quick`
patch by writing the merged spec to a temporary file) so that a measurement fits in minutes; the
script prints each run's wall time, the median per binary and the ratio old/new, and whether the
two binaries' summaries agree (the numbers of every job, compared to 1e-9 relative).

Usage: scripts/bench_experiments.py OLD NEW SPEC [--patch JSON] [--reps 3] [--threads 2]
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import tempfile
import time


def merge(base, patch):
    if isinstance(base, dict) and isinstance(patch, dict):
        out = dict(base)
        for k, v in patch.items():
            out[k] = merge(base.get(k), v) if k in base else v
        return out
    return patch


def numbers(v, prefix=""):
    """Every number in a JSON value with its path, wall-clock fields left out."""
    if isinstance(v, dict):
        for k, x in v.items():
            if k in ("seconds", "wall_seconds", "started", "finished"):
                continue
            yield from numbers(x, f"{prefix}/{k}")
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from numbers(x, f"{prefix}/{i}")
    elif isinstance(v, (int, float)) and not isinstance(v, bool):
        yield prefix, float(v)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("spec")
    ap.add_argument("--patch", default="{}")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    with open(args.spec) as f:
        spec = merge(json.load(f), json.loads(args.patch))
    spec.pop("quick", None)
    times = {"old": [], "new": []}
    summaries = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "spec.json")
        with open(path, "w") as f:
            json.dump(spec, f)
        for rep in range(args.reps):
            for name in ("old", "new"):
                out = os.path.join(tmp, f"{name}-{rep}")
                t0 = time.perf_counter()
                subprocess.run([getattr(args, name), "--threads", str(args.threads), "run", path, "--out", out],
                               check=True, capture_output=True)
                times[name].append(time.perf_counter() - t0)
                with open(os.path.join(out, "summary.json")) as f:
                    summaries[name] = json.load(f)
                print(f"{name} rep {rep}: {times[name][-1]:.2f} s", flush=True)
    old, new = statistics.median(times["old"]), statistics.median(times["new"])
    a, b = dict(numbers(summaries["old"]["jobs"])), dict(numbers(summaries["new"]["jobs"]))
    differ = [k for k in a if k in b and not math.isclose(a[k], b[k], rel_tol=1e-9, abs_tol=1e-12)]
    print(f"{os.path.basename(args.spec)} {args.patch}: old {old:.2f} s, new {new:.2f} s, ratio {old / new:.2f}; "
          f"{len(differ)} of {len(a)} summary numbers differ beyond 1e-9" + (f" (e.g. {differ[:3]})" if differ else ""))
    print("JSON " + json.dumps({"spec": args.spec, "patch": args.patch, "old": times["old"], "new": times["new"],
                                "ratio": old / new, "differ": len(differ), "numbers": len(a)}))


if __name__ == "__main__":
    main()
