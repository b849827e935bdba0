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

Writes DIR/rounds.jsonl (every figure of every round) and DIR/table.md, and prints the table.
DIR is new for each run (default: target/bench-rounds/<date-time>); a folder that already holds a
run is refused, not overwritten.
"""
import argparse
import datetime
import json
import os
import re
import statistics
import subprocess
import sys

import bench_vs_peers as peers

ROOT = peers.ROOT


class RunFailed(Exception):
    """A benchmark or peer command that could not run or exited with an error."""


def run(cmd, env):
    """The standard output of `cmd`; RunFailed names the command and its error output."""
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=dict(os.environ, **env))
    except OSError as e:
        raise RunFailed(f"cannot run {cmd[0]}: {e}") from e
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        raise RunFailed(f"`{' '.join(cmd)}` exited with status {done.returncode}:\n{tail}")
    return done.stdout


def bench(exe, args, env=None):
    """The `JSON {...}` figures of one `optinf bench` call, by name."""
    return peers.optinf_figures(run([exe, "bench", "--json"] + args, env or {}).splitlines())


def own_peers(python, export, logs):
    """The peers' `JSON {...}` figures, each a dict with its name."""
    os.makedirs(logs, exist_ok=True)
    figs = []
    for script, args in peers.OWN_PEERS:
        out = run([python, os.path.join(ROOT, "scripts", "peers", script), export] + args, peers.BLAS_ONE_THREAD)
        with open(os.path.join(logs, script.replace(".py", ".log")), "w") as f:
            f.write(out)
        figs += [json.loads(line[5:]) for line in out.splitlines() if line.startswith("JSON ")]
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
    ap.add_argument("--out", help="a new folder for the results (default: target/bench-rounds/<date-time>)")
    a = ap.parse_args()
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    a.out = a.out or os.path.join(ROOT, "target", "bench-rounds", stamp)
    if os.path.exists(os.path.join(a.out, "rounds.jsonl")):
        sys.exit(f"bench_rounds: {a.out} already holds a run (rounds.jsonl); give a new folder with --out")
    for exe in (a.old, a.new):
        if not os.access(exe, os.X_OK):
            sys.exit(f"bench_rounds: {exe} is not an executable; give the paths of two optinf binaries")
    os.makedirs(a.out, exist_ok=True)
    rounds = []
    with open(os.path.join(a.out, "rounds.jsonl"), "w") as f:
        for r in range(a.rounds):
            try:
                rounds.append(one_round(a, r))
            except RunFailed as e:
                sys.exit(f"bench_rounds: round {r + 1}: {e}\n(the finished rounds are in {a.out}/rounds.jsonl)")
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
