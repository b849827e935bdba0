#!/usr/bin/env python3
"""scikit-learn's LogisticRegression (multinomial, lbfgs, sample_weight) on the weighted activation
fit of the pendulum imitation model's first M-step: the peer of `optinf bench`'s
`softmax_fit/pendulum/{5,50}` (issue 16), on the same numbers, read from the files that
`OPTINF_BENCH_EXPORT=DIR optinf bench --only softmax_fit` writes (DIR/pendulum_<episodes>.json).

The soft targets y_t(·) become K weighted hard samples per row (class o with weight w̃_t y_t(o)),
which gives scikit-learn the same log-likelihood Σ_t w̃_t Σ_o y_t(o) log π(o | φ_t). The features hold
a constant column, so there is no separate intercept; C = 1/λ with optinf's λ = 0.01 samples. The
penalty differs in form (scikit-learn penalises all K classes' weights, optinf the K − 1 free ones
against the reference class), and on these nearly separable data the penalty is a quarter of J, so
the two optima differ: the script prints each objective at both solutions, so that each solver can be
seen to reach the optimum of its own form (a solver that stopped early is lower in its own form).
Two figures: scikit-learn's default tolerance (1e-4) and tol=1e-10.

Usage: softmax_sklearn.py DIR [--reps 7]   Prints a human line and a `JSON {...}` line per figure.
"""
import argparse
import json
import os
import statistics
import sys
import time
import warnings

import numpy as np
import sklearn
from sklearn.linear_model import LogisticRegression


def objective(theta, x, y, w, l2):
    """optinf's J(θ) for (K − 1) × d weights against the last class."""
    z = np.concatenate([x @ theta.T, np.zeros((x.shape[0], 1))], axis=1)
    m = z.max(axis=1, keepdims=True)
    lp = z - (m + np.log(np.exp(z - m).sum(axis=1, keepdims=True)))
    return float((w[:, None] * y * lp).sum() - 0.5 * l2 * (theta * theta).sum())


def objective_sklearn(coef, x, y, w, l2):
    """scikit-learn's objective (as a gain): the same log-likelihood, (λ/2)‖W‖² over all K rows."""
    z = x @ coef.T
    m = z.max(axis=1, keepdims=True)
    lp = z - (m + np.log(np.exp(z - m).sum(axis=1, keepdims=True)))
    return float((w[:, None] * y * lp).sum() - 0.5 * l2 * (coef * coef).sum())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args()
    print(f"scikit-learn {sklearn.__version__} numpy {np.__version__}")
    for episodes in (5, 50):
        path = os.path.join(a.dir, f"pendulum_{episodes}.json")
        if not os.path.exists(path):
            continue
        with open(path) as f:
            ex = json.load(f)
        fit = ex["activation_fit"]
        x = np.array(ex["quad"])
        y = np.array(fit["targets"])
        w = np.array(fit["weights"])
        w = w * (fit["mass"] / w.sum())
        k = y.shape[1]
        n = x.shape[0]
        xs = np.repeat(x, k, axis=0)
        labels = np.tile(np.arange(k), n)
        sw = (w[:, None] * y).reshape(-1)
        keep = sw > 0
        xs, labels, sw = xs[keep], labels[keep], sw[keep]
        theta_optinf = np.array(fit["fitted"]).reshape(k - 1, x.shape[1])
        j_optinf = objective(theta_optinf, x, y, w, fit["l2"])
        for tol, label in ((1e-4, "default tol"), (1e-10, "tol=1e-10")):
            # This pass's data and tolerance bound as defaults (ruff B023); run() is only called within this pass.
            def run(fit=fit, tol=tol, xs=xs, labels=labels, sw=sw):
                clf = LogisticRegression(C=1.0 / fit["l2"], solver="lbfgs", fit_intercept=False,
                                         tol=tol, max_iter=10_000)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    clf.fit(xs, labels, sample_weight=sw)
                return clf
            clf = run()
            times = []
            for _ in range(a.reps):
                t0 = time.perf_counter()
                clf = run()
                times.append(time.perf_counter() - t0)
            coef = clf.coef_
            theta = coef[:-1] - coef[-1]
            j = objective(theta, x, y, w, fit["l2"])
            # optinf's solution in scikit-learn's parameters: the K rows centred (least norm).
            full = np.concatenate([theta_optinf, np.zeros((1, x.shape[1]))])
            centred = full - full.mean(axis=0)
            js, js_optinf = (objective_sklearn(c, x, y, w, fit["l2"]) for c in (coef, centred))
            med = statistics.median(times)
            name = f"sklearn LogisticRegression lbfgs multinomial {label} pendulum activation episodes={episodes}"
            print(f"{name}: median {med * 1e3:.2f} ms (min {min(times) * 1e3:.2f}, max {max(times) * 1e3:.2f}) over {a.reps} reps; "
                  f"{int(np.max(clf.n_iter_))} iterations; optinf's J at its solution {j:.10f}, at optinf's {j_optinf:.10f}; "
                  f"scikit-learn's objective at its solution {js:.10f}, at optinf's {js_optinf:.10f}")
            print("JSON " + json.dumps({"name": name, "median_s": med, "min_s": min(times), "max_s": max(times),
                                        "reps": a.reps, "objective": j, "objective_optinf": j_optinf,
                                        "objective_sklearn_form": js, "objective_sklearn_form_optinf": js_optinf}))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
