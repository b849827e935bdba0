"""Peer of optinf's `estep_batch/K{k}/N1000xT100`: hmmlearn's score_samples(X, lengths) on the
same option model written as an ordinary HMM over the 2K pairs (option o, termination b).

The model and data come from optinf itself, so both sides run on the same numbers:

    OPTINF_BENCH_EXPORT=target/bench-data optinf bench --only estep_batch/K
    python scripts/peers/estep_batch_hmmlearn.py target/bench-data [reps]

Each `estep_batch_K{k}.json` holds a time-homogeneous option model (activation eta(o),
termination beta(o), categorical sub-policies pi(a|o)), 1000 trajectories of 100 actions, and
optinf's log-likelihood and first posterior. The expanded HMM has state b*K + o (optinf's
posterior layout):

    start(o, 1) = eta(o),             start(o, 0) = 0
    P[(o', .) -> (o, 0)] = (1 - beta(o')) [o == o']
    P[(o', .) -> (o, 1)] = beta(o') eta(o)
    emission((o, b), a) = pi(a | o)

Before timing, the script checks that hmmlearn's log-likelihood matches optinf's to 1e-9
(relative) and its posteriors of the first trajectory to 1e-9 (absolute). Timed: score_samples
with implementation='scaling' and 'log' (forward, backward and posteriors, single-threaded C).
Prints a human line and a 'JSON {...}' line per figure, as the peers in bench/ do.
"""
import glob
import json
import os
import platform
import statistics
import sys
import time
import warnings

import hmmlearn
import numpy as np
from hmmlearn.hmm import CategoricalHMM


def expanded_hmm(m, impl):
    k = m["options"]
    eta = np.array(m["activation"])
    beta = np.array(m["termination"])
    emission = np.array(m["emission"])
    start = np.concatenate([np.zeros(k), eta])
    trans = np.zeros((2 * k, 2 * k))
    for prev in range(2 * k):
        o_prev = prev % k
        trans[prev, o_prev] = 1.0 - beta[o_prev]
        trans[prev, k:] = beta[o_prev] * eta
    hmm = CategoricalHMM(n_components=2 * k, n_features=m["symbols"], implementation=impl,
                         init_params="", params="")
    hmm.startprob_ = start
    hmm.transmat_ = trans
    hmm.emissionprob_ = np.vstack([emission, emission])
    return hmm


def timed(fn, reps):
    fn()
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def report(name, times, work):
    med = statistics.median(times)
    print(f"{name}: median {med * 1e3:.2f} ms (min {min(times) * 1e3:.2f}, "
          f"max {max(times) * 1e3:.2f}) over {len(times)} reps; {work / med:,.0f} steps/s")
    print("JSON " + json.dumps({"name": name, "median_s": med, "min_s": min(times), "max_s": max(times),
                                "reps": len(times), "work": work, "unit": "steps",
                                "per_s_median": work / med}))
    sys.stdout.flush()


def main():
    folder = sys.argv[1] if len(sys.argv) > 1 else os.path.join("target", "bench-data")
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 7
    files = sorted(glob.glob(os.path.join(folder, "estep_batch_K*.json")),
                   key=lambda p: int(p.rsplit("K", 1)[1].split(".")[0]))
    if not files:
        sys.exit(f"no estep_batch_K*.json in {folder}: run "
                 f"OPTINF_BENCH_EXPORT={folder} optinf bench --only estep_batch/K first")
    print(f"python {platform.python_version()} numpy {np.__version__} hmmlearn {hmmlearn.__version__}")
    warnings.filterwarnings("ignore")
    for path in files:
        with open(path) as f:
            m = json.load(f)
        k, lengths = m["options"], m["lengths"]
        x = np.array(m["actions"], dtype=np.int64).reshape(-1, 1)
        steps, n, t_len = len(x), len(lengths), lengths[0]
        for impl in ["scaling", "log"]:
            hmm = expanded_hmm(m, impl)
            ll, post = hmm.score_samples(x, lengths)
            rel = abs(ll - m["log_likelihood"]) / abs(m["log_likelihood"])
            if rel > 1e-9:
                sys.exit(f"{path} impl={impl}: log-likelihood {ll} vs optinf's {m['log_likelihood']}")
            first = np.array(m["first_posterior"])
            gap = np.abs(post[:lengths[0]] - first).max()
            if gap > 1e-9:
                sys.exit(f"{path} impl={impl}: first posterior differs from optinf's by {gap:.2e}")
            # This pass's model and data bound as defaults (ruff B023); the lambda is only timed within this pass.
            times = timed(lambda hmm=hmm, x=x, lengths=lengths: hmm.score_samples(x, lengths), reps)
            report(f"hmmlearn score_samples(X, lengths) expanded option HMM impl={impl} "
                   f"K={k} ({2 * k} states) N={n}xT={t_len}", times, steps)


if __name__ == "__main__":
    main()
