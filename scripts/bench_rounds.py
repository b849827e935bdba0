#!/usr/bin/env python3
"""Issue 16's figures side by side, in rounds: an old and a new `optinf` binary, and the peers of
scripts/peers/ next to the new one. The machine is shared and its speed drifts within minutes, so
every ratio is formed within one round (old and new, or optinf and its peer, run one after the
other); the table gives the median of the rounds' ratios, its verdict against issue 16's target,
and their range.

Usage: scripts/bench_rounds.py OLD NEW [--rounds 3] [--peers-python PY] [--out DIR]

Each round runs, in this order:
- `bench --only em_iteration --threads T --json` of OLD, then NEW, for T = 1 and 2;
- `bench --only softmax_fit --only estep_batch/K --threads 1 --json` of NEW (the first round also
  exports their data: OPTINF_BENCH_EXPORT=DIR/export);
- the peers of scripts/peers/ (numpy EM reference, scikit-learn, hmmlearn) on that data, with BLAS
  on one thread, under --peers-python (numpy, scipy, scikit-learn and hmmlearn installed).
The binary of 06b8b21 (before the M-step work) names its EM figure `em_iteration/pendulum`, its
5-demonstration figure; it has no 50-demonstration figure and no batched E-step.

Writes DIR/rounds.jsonl (every figure of every round) and DIR/table.md (default DIR:
target/bench-rounds), and prints the table.
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys

import bench_vs_peers as peers

ROOT = peers.ROOT
BLAS_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def bench(exe, args, env=None):
    """The `JSON {...}` figures of one `optinf bench` call, by name."""
    run = subprocess.run([exe, "bench", "--json"] + args, cwd=ROOT, check=True, capture_output=True, text=True,
                         env=dict(os.environ, **(env or {})))
    figs = {}
    for line in run.stdout.splitlines():
        line = line.strip().removeprefix("JSON ")
        if line.startswith("{"):
            v = json.loads(line)
            figs[v["name"]] = v
    return figs


def own_peers(python, export, logs):
    """The peers' `JSON {...}` figures, each a dict with its name."""
    os.makedirs(logs, exist_ok=True)
    figs = []
    for script, args in peers.OWN_PEERS:
        run = subprocess.run([python, os.path.join(ROOT, "scripts", "peers", script), export] + args, check=True,
                             capture_output=True, text=True, env=dict(os.environ, **BLAS_ONE_THREAD))
        with open(os.path.join(logs, script.replace(".py", ".log")), "w") as f:
            f.write(run.stdout)
        figs += [json.loads(line[5:]) for line in run.stdout.splitlines() if line.startswith("JSON ")]
    return figs


def one_round(a, r):
    fig = {}
    for threads in (1, 2):
        for who, exe in (("old", a.old), ("new", a.new)):
            for name, v in bench(exe, ["--only", "em_iteration", "--threads", str(threads)]).items():
                name = "em_iteration/pendulum/5" if name == "em_iteration/pendulum" else name
                fig[f"{who} t{threads} {name}"] = v["median_s"]
    export = os.path.join(a.out, "export")
    env = {"OPTINF_BENCH_EXPORT": export} if r == 0 else None
    own = bench(a.new, ["--only", "softmax_fit", "--only", "estep_batch/K", "--threads", "1"], env)
    for name, v in own.items():
        fig[f"new t1 {name}"] = v["median_s"]
    for v in own_peers(a.peers_python, export, os.path.join(a.out, "peers", "own")):
        fig[f"peer {v['name']}"] = v["median_s"]
    return fig


def peer_key(fig, pattern):
    return next((k for k in fig if k.startswith("peer ") and re.search(pattern, k[5:])), None)


def rows(rounds):
    """(figure, target, [(ours, theirs) per round]) for every ratio of the table, times in s."""
    out = []

    def add(what, target, mine, theirs):
        pairs = [(f[mine], f[theirs]) for f in rounds if mine in f and theirs and theirs in f]
        if pairs:
            out.append((what, target, pairs))

    for e in (5, 50):
        for t in (1, 2):
            add(f"`em_iteration/pendulum/{e}`, {t} thread{'s' if t > 1 else ''}, vs the old binary",
                5 if e == 5 else None, f"new t{t} em_iteration/pendulum/{e}", f"old t{t} em_iteration/pendulum/{e}")
    for e in (5, 50):
        for t in (1, 2):
            pattern = rf"reference: numpy EM iteration pendulum episodes={e}$"
            add(f"EM iteration, {e} demonstrations, {t} thread{'s' if t > 1 else ''}, vs the numpy reference", 50,
                f"new t{t} em_iteration/pendulum/{e}", peer_key(rounds[0], pattern))
    for e in (5, 50):
        for tol, target in (("default tol", 20), ("tol=1e-10", None)):
            pattern = rf"sklearn LogisticRegression .* {tol} pendulum activation episodes={e}$"
            add(f"softmax fit, {e} demonstrations, vs scikit-learn lbfgs ({tol})", target,
                f"new t1 softmax_fit/pendulum/{e}", peer_key(rounds[0], pattern))
    for k in (2, 3, 4, 8):
        target = 3 if k <= 4 else None
        for size in ("N1000xT100", "N40xT100"):
            add(f"`estep_batch/K{k}/{size}` vs the per-trajectory kernel", target if size == "N1000xT100" else None,
                f"new t1 estep_batch/K{k}/{size}", f"new t1 estep_batch/K{k}/{size}/per_trajectory")
        for impl in ("scaling", "log"):
            pattern = rf"hmmlearn score_samples\(X, lengths\) .* impl={impl} K={k} "
            add(f"`estep_batch/K{k}/N1000xT100` vs hmmlearn ({impl})", 30 if k <= 4 and impl == "scaling" else None,
                f"new t1 estep_batch/K{k}/N1000xT100", peer_key(rounds[0], pattern))
    return out


def span(values, fmt):
    lo, hi = min(values), max(values)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}–{fmt.format(hi)}"


def table(rounds):
    lines = ["| figure | optinf | baseline | speed-up | target |", "| --- | --- | --- | --- | --- |"]
    for what, target, pairs in rows(rounds):
        ratios = [b / a for a, b in pairs]
        middle = statistics.median(ratios)
        verdict = "" if target is None else (" ✓" if middle >= target else " ✗")
        lines.append(f"| {what} | {span([a * 1e3 for a, _ in pairs], '{:.3g}')} ms "
                     f"| {span([b * 1e3 for _, b in pairs], '{:.3g}')} ms "
                     f"| **{middle:.2f}×**{verdict} ({span(ratios, '{:.2f}')}) | {f'{target}×' if target else ''} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--peers-python", default=os.environ.get("PEERS_PY", sys.executable))
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench-rounds"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rounds = []
    with open(os.path.join(a.out, "rounds.jsonl"), "w") as f:
        for r in range(a.rounds):
            rounds.append(one_round(a, r))
            f.write(json.dumps(rounds[-1]) + "\n")
            f.flush()
            print(f"round {r + 1} of {a.rounds} done", file=sys.stderr)
    text = (f"{a.rounds} rounds. Speed-up: the median of the rounds' ratios (each formed within its round), "
            f"the verdict on it, and their range; times: the range of the rounds' medians.\n\n" + table(rounds))
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    sys.exit(main())
