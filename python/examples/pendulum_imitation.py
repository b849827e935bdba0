"""The pendulum imitation of the paper (Sect. 5.1) from Python.

Records 5 demonstrations of the swing-up expert, fits an option model with 3 options by EM,
rolls the fitted hierarchical policy out in the pendulum (a Gymnasium environment), and plots
the policy map — the option the activation picks and its mean torque over (θ, θ̇) — with the
rollout on top.

    python python/examples/pendulum_imitation.py [--out pendulum_policy_map.png]
"""

import argparse
import json
import pathlib

import gymnasium
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import optinf

REPO = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="pendulum_policy_map.png")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    # 1. Demonstrations of the swing-up expert (as `optinf demos --env pendulum` records them).
    demos = optinf.record_demonstrations({"type": "pendulum"}, episodes=5, seed=args.seed)
    print(demos)

    # 2. Three options fitted by EM, with the experiment's model spec.
    spec = json.loads((REPO / "experiments" / "pendulum-imitation.json").read_text())["model"]
    model = optinf.OptionModel.from_spec(spec, demos)
    report = model.fit(demos, seed=args.seed)
    print(f"log-likelihood {report.log_likelihood[0]:.1f} -> {report.log_likelihood[-1]:.1f} "
          f"after {report.iterations} EM iterations; option usage {np.round(report.option_usage[-1], 2)}")

    # 3. A rollout of the hierarchical policy in the pendulum, through Gymnasium.
    env = gymnasium.make("optinf/Pendulum-v0")
    policy = model.policy(seed=args.seed)
    obs, _ = env.reset(seed=args.seed)
    policy.reset()
    states, options, ret = [], [], 0.0
    while True:
        action, option = policy.act(obs)
        states.append(obs)
        options.append(option)
        obs, reward, terminated, truncated, _ = env.step(action)
        ret += reward
        if terminated or truncated:
            break
    states = np.array(states)
    theta = np.arctan2(states[:, 0], states[:, 1])
    print(f"rollout: {len(states)} steps, return {ret:.1f}, final |θ| {abs(theta[-1]):.2f} rad")

    # 4. The policy map: over a grid of (θ, θ̇), the option drawn from π(o|s) and its mean torque.
    thetas = np.linspace(-np.pi, np.pi, 61)
    omegas = np.linspace(-16, 16, 49)
    mean_policy = model.policy(seed=args.seed, deterministic=True)
    option_map = np.zeros((len(omegas), len(thetas)))
    torque_map = np.zeros_like(option_map)
    for i, w in enumerate(omegas):
        for j, t in enumerate(thetas):
            mean_policy.reset()
            a, o = mean_policy.act([np.sin(t), np.cos(t), w])
            option_map[i, j], torque_map[i, j] = o, a[0]

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    extent = [thetas[0], thetas[-1], omegas[0], omegas[-1]]
    im0 = axes[0].imshow(option_map, origin="lower", aspect="auto", extent=extent, cmap="tab10", vmin=0, vmax=9)
    axes[0].set_title("option drawn from π(o | s)")
    im1 = axes[1].imshow(torque_map, origin="lower", aspect="auto", extent=extent, cmap="coolwarm")
    axes[1].set_title("mean torque of that option [Nm]")
    fig.colorbar(im1, ax=axes[1])
    for ax in axes:
        ax.scatter(theta, states[:, 2], c=options, cmap="tab10", vmin=0, vmax=9, s=8, edgecolors="k", linewidths=0.3)
        ax.set_xlabel("θ [rad] (0 upright)")
    axes[0].set_ylabel("θ̇ [rad/s]")
    del im0
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"policy map written to {args.out}")


if __name__ == "__main__":
    main()
