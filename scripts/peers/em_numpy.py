#!/usr/bin/env python3
"""A numpy reference of one EM iteration of the pendulum imitation model (issue 16), the peer of
`optinf bench`'s `em_iteration/pendulum/{5,50}`: the same model (3 options, softmax activation and
logistic terminations on the squared-expansion features, linear-Gaussian sub-policies on the state
plus a bias), the same data and the same initial parameters, read from the files that
`OPTINF_BENCH_EXPORT=DIR optinf bench --only softmax_fit` writes (DIR/pendulum_<episodes>.json).

E-step: the option HMM's scaled forward-backward recursion (docs/algorithms.md § 3), vectorised over
trajectories and options (one numpy step per time step). M-step (docs/algorithms.md § 4, 11, 12, 16):
weighted ridge least squares and covariance per sub-policy; Newton/IRLS with a backtracking line
search for each logistic termination and the softmax activation (Hessians as weighted Xᵀ D X
products), stopping like optinf's solver (half the Newton decrement ≤ 1e-12 · max(1, mass), or
after a step ≤ 1e-3 times the gain the fit has made, docs/algorithms.md#em-newton-stop; then the
last step). Before timing, the script checks that its log-likelihood after one iteration equals optinf's.

Usage: em_numpy.py DIR [--reps 7]   Prints a human line and a `JSON {...}` line per episode count.
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

L2 = 0.01
RIDGE = 1e-6
MIN_STD = 1e-3
TOLERANCE = 1e-12
GAIN_TOLERANCE = 1e-3
MAX_ITERATIONS = 100


def log_softmax_ref(z):
    """log π for logits z (T × (C − 1)), the last class the reference with logit 0."""
    full = np.concatenate([z, np.zeros((z.shape[0], 1))], axis=1)
    m = full.max(axis=1, keepdims=True)
    return full - (m + np.log(np.exp(full - m).sum(axis=1, keepdims=True)))


def newton_logit(x, y, w, theta):
    """Maximises Σ_t w_t Σ_o y_t(o) log π(o | x_t) − (λ/2)‖θ‖² over θ ((C − 1) × d), from θ."""
    mass = w.sum()
    if mass <= 0:
        return theta
    r, d = theta.shape
    u = w * y.sum(axis=1)
    wy = w[:, None] * y[:, :r]
    threshold = TOLERANCE * max(1.0, mass)

    def objective(th):
        lp = log_softmax_ref(x @ th.T)
        return float((w[:, None] * y * lp).sum() - 0.5 * L2 * (th * th).sum()), lp

    j, lp = objective(theta)
    j0 = j
    for k in range(MAX_ITERATIONS):
        p = np.exp(lp[:, :r])
        g = ((wy - u[:, None] * p).T @ x - L2 * theta).reshape(-1)
        h = np.empty((r * d, r * d))
        for o in range(r):
            for o2 in range(o, r):
                c = u * p[:, o] * ((1.0 if o == o2 else 0.0) - p[:, o2])
                block = (x * c[:, None]).T @ x
                h[o * d:(o + 1) * d, o2 * d:(o2 + 1) * d] = block
                h[o2 * d:(o2 + 1) * d, o * d:(o + 1) * d] = block.T
        h[np.diag_indices_from(h)] += L2
        step = np.linalg.solve(h, g)
        dec = float(g @ step)
        if dec / 2 <= threshold or (k > 0 and dec / 2 <= GAIN_TOLERANCE * (j - j0)):
            trial = theta + step.reshape(r, d)
            jt, _ = objective(trial)
            if jt >= j - 1e-12 * max(1.0, abs(j)):
                theta = trial
            return theta
        t = 1.0
        while t > 1e-12:
            trial = theta + t * step.reshape(r, d)
            jt, lpt = objective(trial)
            if np.isfinite(jt) and jt >= j + 1e-4 * t * dec:
                theta, j, lp = trial, jt, lpt
                break
            t *= 0.5
        else:
            return theta
    return theta


class Model:
    def __init__(self, ex):
        self.k = ex["options"]
        ini = ex["initial"]
        dq = len(ex["quad"][0])
        self.act = np.array(ini["activation"]).reshape(self.k - 1, dq)
        self.term = [np.array(t).reshape(1, dq + 1) for t in ini["terminations"]]
        da = len(ex["actions"][0])
        dl = len(ex["lin"][0])
        self.w = [np.array(s[:da * dl]).reshape(da, dl) for s in ini["sub_policies"]]
        self.cov = [np.array(s[da * dl:]).reshape(da, da) for s in ini["sub_policies"]]


def e_step(model, quad, quad1, lin, actions, n, t_len):
    """Posteriors (stay, switch: N × T × K) and log p(τ) summed over the N trajectories."""
    k = model.k
    eta = np.exp(log_softmax_ref(quad @ model.act.T)).reshape(n, t_len, k)
    beta = np.stack([1.0 / (1.0 + np.exp(-(quad1 @ th.T)[:, 0])) for th in model.term], axis=1).reshape(n, t_len, k)
    loglik = np.empty((n * t_len, k))
    for o in range(k):
        res = actions - lin @ model.w[o].T
        chol = np.linalg.cholesky(model.cov[o])
        z = np.linalg.solve(chol, res.T)
        loglik[:, o] = -0.5 * (z * z).sum(axis=0) - np.log(np.diag(chol)).sum() - 0.5 * actions.shape[1] * np.log(2 * np.pi)
    loglik = loglik.reshape(n, t_len, k)
    top = loglik.max(axis=2, keepdims=True)
    lik = np.exp(loglik - top)
    a_stay = np.zeros((n, t_len, k))
    a_switch = np.zeros((n, t_len, k))
    c = np.empty((n, t_len))
    a_switch[:, 0] = eta[:, 0] * lik[:, 0]
    c[:, 0] = a_switch[:, 0].sum(axis=1)
    a_switch[:, 0] /= c[:, 0, None]
    for t in range(1, t_len):
        m = a_stay[:, t - 1] + a_switch[:, t - 1]
        a_stay[:, t] = m * (1.0 - beta[:, t]) * lik[:, t]
        a_switch[:, t] = (m * beta[:, t]).sum(axis=1, keepdims=True) * eta[:, t] * lik[:, t]
        c[:, t] = a_stay[:, t].sum(axis=1) + a_switch[:, t].sum(axis=1)
        a_stay[:, t] /= c[:, t, None]
        a_switch[:, t] /= c[:, t, None]
    b = np.ones((n, k))
    stay = np.empty_like(a_stay)
    switch = np.empty_like(a_switch)
    stay[:, -1] = a_stay[:, -1]
    switch[:, -1] = a_switch[:, -1]
    for t in range(t_len - 1, 0, -1):
        lb = lik[:, t] * b
        b = ((1.0 - beta[:, t]) * lb + beta[:, t] * (eta[:, t] * lb).sum(axis=1, keepdims=True)) / c[:, t, None]
        stay[:, t - 1] = a_stay[:, t - 1] * b
        switch[:, t - 1] = a_switch[:, t - 1] * b
    return stay, switch, float(np.log(c).sum() + top.sum())


def m_step(model, stay, switch, quad, quad1, lin, actions, n, t_len):
    k = model.k
    marginal = (stay + switch).reshape(n * t_len, k)
    for o in range(k):
        w = marginal[:, o]
        xw = lin * w[:, None]
        normal = lin.T @ xw + RIDGE * np.eye(lin.shape[1])
        wt = np.linalg.solve(normal, xw.T @ actions)
        res = actions - lin @ wt
        s = (res * w[:, None]).T @ res / w.sum()
        lam, vec = np.linalg.eigh((s + s.T) / 2)
        lam = np.maximum(lam, MIN_STD ** 2)
        model.w[o] = wt.T
        model.cov[o] = (vec * lam) @ vec.T
    prev = np.concatenate([np.zeros((n, 1, k)), (stay + switch)[:, :-1]], axis=1).reshape(n * t_len, k)
    st = stay.reshape(n * t_len, k)
    for o in range(k):
        p = prev[:, o]
        ok = p > 0
        y = np.where(ok, np.clip(1.0 - st[:, o] / np.where(ok, p, 1.0), 0.0, 1.0), 0.5)
        targets = np.stack([y, 1.0 - y], axis=1)
        model.term[o] = newton_logit(quad1, targets, np.where(ok, p, 0.0), model.term[o])
    sw = switch.reshape(n * t_len, k)
    total = sw.sum(axis=1)
    targets = np.where(total[:, None] > 0, sw / np.where(total > 0, total, 1.0)[:, None], 1.0 / k)
    model.act = newton_logit(quad, targets, total, model.act)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args()
    print(f"numpy {np.__version__}")
    for episodes in (5, 50):
        path = os.path.join(a.dir, f"pendulum_{episodes}.json")
        if not os.path.exists(path):
            continue
        with open(path) as f:
            ex = json.load(f)
        lengths = ex["lengths"]
        n, t_len = len(lengths), lengths[0]
        assert all(length == t_len for length in lengths), "the reference needs equal lengths"
        quad = np.array(ex["quad"])
        quad1 = np.concatenate([quad, np.ones((quad.shape[0], 1))], axis=1)
        lin = np.array(ex["lin"])
        actions = np.array(ex["actions"])

        # This pass's data bound as defaults (ruff B023); it is only called within this pass, so nothing changes.
        def iteration(ex=ex, quad=quad, quad1=quad1, lin=lin, actions=actions, n=n, t_len=t_len):
            model = Model(ex)
            stay, switch, ll = e_step(model, quad, quad1, lin, actions, n, t_len)
            m_step(model, stay, switch, quad, quad1, lin, actions, n, t_len)
            return model, ll

        model, ll0 = iteration()
        ll1 = e_step(model, quad, quad1, lin, actions, n, t_len)[2]
        for mine, theirs, what in ((ll0, ex["log_likelihood_initial"], "initial"),
                                   (ll1, ex["log_likelihood_after_one_iteration"], "after one iteration")):
            if abs(mine - theirs) > 1e-8 * abs(theirs):
                sys.exit(f"the numpy reference's log-likelihood {what} is {mine}, optinf's {theirs}")
        times = []
        iteration()
        for _ in range(a.reps):
            t0 = time.perf_counter()
            iteration()
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        name = f"reference: numpy EM iteration pendulum episodes={episodes}"
        print(f"{name}: median {med * 1e3:.2f} ms (min {min(times) * 1e3:.2f}, max {max(times) * 1e3:.2f}) over {a.reps} reps; "
              f"log-likelihood {ll0:.6f} -> {ll1:.6f} (optinf {ex['log_likelihood_after_one_iteration']:.6f})")
        print("JSON " + json.dumps({"name": name, "median_s": med, "min_s": min(times), "max_s": max(times),
                                    "reps": a.reps, "log_likelihood_after_one_iteration": ll1}))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
