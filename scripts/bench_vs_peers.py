#!/usr/bin/env python3
"""Runs optinf's benchmark suite and the peer benchmarks back to back, then prints one table of
ratios (issue 8). Both sides run in the same session on the same machine: quote the ratios, not
the absolute times (the machines are shared and noisy).

Usage: scripts/bench_vs_peers.py [--quick] [--peers-dir PEERS] [--out DIR]
                                 [--skip-peers] [--skip-optinf]
Writes DIR/optinf.jsonl, DIR/peers/*.log and DIR/table.md (default DIR: target/bench-vs-peers).
PEERS is the folder of the peer benchmark scripts (run_peers.sh); they are not part of this
repository, and the default is a folder shared/bench beside it.
The peers' virtual environment is made by the peer script on first use (mushroom-rl, hmmlearn).
The peers in scripts/peers/ (a numpy reference EM iteration, scikit-learn's LogisticRegression,
hmmlearn 0.3.3 on the batched E-step's option models) run with --peers-python (numpy, scipy,
scikit-learn and hmmlearn installed) on the data that the pendulum and estep_batch figures export
(OPTINF_BENCH_EXPORT), so both sides compute the same numbers.
"""
import argparse
import datetime
import glob
import json
import os
import platform
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (optinf figure, peer figure regex, what is compared, how: "time" = peer time / optinf time,
#  "rate" = optinf rate / peer rate, target speed-up from issue 8 or None)
PAIRS = [
    ("estep/K8/T100000", r"score_samples .*impl=scaling K=16 T=100000", "E-step, 8 options = 16-state HMM, T = 1e5", "time", 20),
    ("estep/K20/T100000", r"score_samples .*impl=scaling K=40 T=100000", "E-step, 20 options = 40-state HMM, T = 1e5", "time", 40),
    ("estep/K8/T100000", r"score_samples .*impl=log K=16 T=100000",
     "E-step vs hmmlearn's default (log) implementation, 16 states", "time", None),
    ("lspi_fit/10000", r"mushroom LSPI\.fit N=10000 ", "LSPI fit, 10k transitions (100 states x 4 actions)", "time", 50),
    ("lspi_fit/50000", r"mushroom LSPI\.fit N=50000 ", "LSPI fit, 50k transitions", "time", None),
    ("lspi_fit/10000", r"reference: vectorised numpy tabular LSPI N=10000", "LSPI fit, 10k, vs vectorised numpy", "time", None),
    ("grid_qlearning_steps", r"mushroom QLearning FiniteMDP grid10x10 p=0\.8",
     "tabular Q-learning env steps/s, 0.8-success grid", "rate", 500),
    ("grid_qlearning_steps", r"plain python/numpy Q-learning loop", "Q-learning steps/s vs a plain Python loop", "rate", None),
    ("reps_update/1000", r"mushroom REPS\._update N=1000 d=10 GaussianCholesky", "REPS update, 1000 samples, d = 10", "time", 10),
    ("pendulum_episodes", r"numpy vectorised batch", "pendulum episodes/s (10 kHz) vs numpy batched", "rate", None),
    ("pendulum_episodes", r"numpy scalar loop", "pendulum episodes/s vs numpy scalar loop", "rate", None),
    ("em_iteration/pendulum/5", r"reference: numpy EM iteration pendulum episodes=5$",
     "EM iteration, pendulum imitation, 3 options, 5 x 100 steps, vs numpy", "time", 50),
    ("em_iteration/pendulum/50", r"reference: numpy EM iteration pendulum episodes=50$",
     "EM iteration, pendulum imitation, 3 options, 50 x 100 steps, vs numpy", "time", 50),
    ("softmax_fit/pendulum/5", r"sklearn LogisticRegression .* default tol pendulum activation episodes=5$",
     "weighted softmax (activation) fit, 500 samples, vs scikit-learn lbfgs", "time", 20),
    ("softmax_fit/pendulum/50", r"sklearn LogisticRegression .* default tol pendulum activation episodes=50$",
     "weighted softmax (activation) fit, 5000 samples, vs scikit-learn lbfgs", "time", 20),
    ("softmax_fit/pendulum/50", r"sklearn LogisticRegression .* tol=1e-10 pendulum activation episodes=50$",
     "weighted softmax fit, 5000 samples, vs scikit-learn lbfgs at tol 1e-10", "time", None),
] + [
    pair
    for k in (2, 3, 4, 8)
    for pair in (
        (f"estep_batch/K{k}/N1000xT100", rf"hmmlearn score_samples\(X, lengths\) .* impl=scaling K={k} ",
         f"batched E-step, {k} options = {2 * k}-state HMM, 1000 x 100 steps, vs hmmlearn (scaling)", "time",
         30 if k <= 4 else None),
        (f"estep_batch/K{k}/N1000xT100", rf"hmmlearn score_samples\(X, lengths\) .* impl=log K={k} ",
         f"the same, {k} options, vs hmmlearn's default (log) implementation", "time", None),
    )
]

# The scripts of scripts/peers/ and the arguments after the data folder.
OWN_PEERS = (("em_numpy.py", []), ("softmax_sklearn.py", []), ("estep_batch_hmmlearn.py", ["3"]))

# The peers run their BLAS on one thread, as optinf's figures run on one.
BLAS_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def optinf_figures(lines):
    """optinf's `JSON {...}` figures among `lines` (of `optinf bench --json`), by name."""
    figs = {}
    for line in lines:
        line = line.strip().removeprefix("JSON ")
        if line.startswith("{"):
            v = json.loads(line)
            figs[v["name"]] = v
    return figs


def run_optinf(out, quick):
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    exe = os.path.join(target, "release", "optinf")
    subprocess.run(["cargo", "build", "--release", "--workspace", "--quiet"], cwd=ROOT, check=True)
    cmd = [exe, "bench", "--json"] + (["--quick"] if quick else [])
    # The pendulum figures write their data for the peers of scripts/peers/ (same numbers).
    env = dict(os.environ, OPTINF_BENCH_EXPORT=os.path.join(out, "export"))
    with open(os.path.join(out, "optinf.jsonl"), "w") as f:
        subprocess.run(cmd, cwd=ROOT, check=True, stdout=f, env=env)


def run_own_peers(out, python):
    """The peers in scripts/peers/ (numpy EM reference, scikit-learn, hmmlearn on the batched
    E-step's data), on the exported data, with BLAS on one thread; their logs go to
    DIR/peers/own/."""
    logs = os.path.join(out, "peers", "own")
    os.makedirs(logs, exist_ok=True)
    env = dict(os.environ, **BLAS_ONE_THREAD)
    for script, args in OWN_PEERS:
        with open(os.path.join(logs, script.replace(".py", ".log")), "w") as f:
            subprocess.run([python, os.path.join(ROOT, "scripts", "peers", script), os.path.join(out, "export")] + args,
                           check=True, stdout=f, env=env)


def run_peers(out, peers_dir):
    env = dict(os.environ, OUT_DIR=os.path.join(out, "peers"))
    subprocess.run(["bash", os.path.join(peers_dir, "run_peers.sh"), "1"], check=True, env=env)


def load_optinf(out):
    with open(os.path.join(out, "optinf.jsonl")) as f:
        return optinf_figures(f)


def load_peers(out):
    figs = []
    for log in sorted(glob.glob(os.path.join(out, "peers", "*", "*.log"))):
        with open(log) as f:
            for line in f:
                if line.startswith("JSON "):
                    figs.append(json.loads(line[5:]))
    return figs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--peers-dir", default=os.path.join(ROOT, "..", "shared", "bench"))
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "bench-vs-peers"))
    ap.add_argument("--skip-peers", action="store_true", help="reuse the peer logs in --out")
    ap.add_argument("--peers-python", default=os.environ.get("PEERS_PY", sys.executable),
                    help="the Python with numpy, scipy and scikit-learn for scripts/peers/ (default: $PEERS_PY or this one)")
    ap.add_argument("--skip-optinf", action="store_true", help="reuse optinf.jsonl in --out")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    if not a.skip_optinf:
        run_optinf(a.out, a.quick)
    if not a.skip_peers:
        run_peers(a.out, a.peers_dir)
        run_own_peers(a.out, a.peers_python)
    ours, peers = load_optinf(a.out), load_peers(a.out)
    rows = []
    for mine, pattern, what, how, target in PAIRS:
        o = ours.get(mine)
        p = next((f for f in peers if re.search(pattern, f["name"])), None)
        if o is None or p is None:
            rows.append(f"| {what} | {mine} | {'missing' if o is None else fmt(o, how)} "
                        f"| {'missing' if p is None else fmt(p, how)} | – | {target or ''} |")
            continue
        ratio = p["median_s"] / o["median_s"] if how == "time" else o["per_s_median"] / p["per_s_median"]
        verdict = "" if target is None else (" ✓" if ratio >= target else " ✗")
        rows.append(f"| {what} | {mine} | {fmt(o, how)} | {fmt(p, how)} | {ratio:,.1f}×{verdict} | {target or ''} |")
    head = [
        (f"Measured {datetime.date.today()} on {platform.node()} "
         f"({os.cpu_count()} cores, {platform.processor() or platform.machine()}), "
         f"optinf single-threaded, peers with BLAS on one thread; optinf {'--quick' if a.quick else 'full'} run."),
        "",
        "| figure | optinf figure | optinf | peer | speed-up | target |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    table = "\n".join(head + rows) + "\n"
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write(table)
    print(table)


def fmt(f, how):
    if how == "rate" and "per_s_median" in f:
        return f"{f['per_s_median']:,.0f} {f.get('unit', '')}/s"
    return f"{f['median_s'] * 1e3:,.3f} ms"


if __name__ == "__main__":
    sys.exit(main())
