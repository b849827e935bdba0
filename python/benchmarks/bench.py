"""A benchmark, not a test: the cost of the Python layer.

1. A Python ``fit`` on the pendulum imitation data against ``optinf fit`` on the same file
   (the best of ``--repeat`` runs each; the program's time includes its start and reading the
   file, so the ratio slightly favours Python). The issue's target: at most 1.1×.
2. ``optinf.rl.train`` on the pendulum as a Python Gymnasium environment (``optinf/Pendulum-v0``,
   whose ``reset``/``step`` are Python calls) against the same environment in Rust
   (``{"type": "pendulum"}``): the callback cost in µs per environment step.

    python python/benchmarks/bench.py --optinf target/release/optinf [--repeat 5]
"""

import argparse
import json
import pathlib
import subprocess
import tempfile
import time

import gymnasium

import optinf

REPO = pathlib.Path(__file__).resolve().parents[2]


def best(f, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--optinf", default=str(REPO / "target" / "release" / "optinf"))
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        spec = json.loads((REPO / "experiments" / "pendulum-imitation.json").read_text())["model"]
        (tmp / "spec.json").write_text(json.dumps(spec))
        demos = optinf.record_demonstrations({"type": "pendulum"}, episodes=5, seed=0)
        demos.save(tmp / "demo.json")
        data = optinf.Dataset.load(tmp / "demo.json")

        def python_fit():
            optinf.OptionModel.from_spec(tmp / "spec.json", data).fit(data)

        def rust_fit():
            subprocess.run(
                [args.optinf, "fit", "--spec", tmp / "spec.json", "--data", tmp / "demo.json",
                 "--out", tmp / "m.json", "--force", "-q"],
                check=True,
            )

        py, rs = best(python_fit, args.repeat), best(rust_fit, args.repeat)
        print(f"fit, pendulum imitation (5 x 100 steps, 3 options): Python {py * 1e3:.1f} ms, "
              f"optinf fit {rs * 1e3:.1f} ms, ratio {py / rs:.3f} (target <= 1.1)")

    model = {
        "options": 2,
        "features": {"quad": {"type": "polynomial", "input": "state", "degree": 2},
                     "lin": {"type": "bias", "input": "state"},
                     "value": {"type": "fourier", "input": "state", "order": 2}},
        "activation": {"type": "softmax", "features": "quad"},
        "termination": {"type": "logistic", "features": "quad", "init_prob": 0.5},
        "sub_policy": {"type": "linear_gaussian", "features": "lin", "init_std": 30.0},
        "init": {"type": "perturb", "scale": 1.0},
    }
    weighter = {"type": "hireps", "value_features": "value", "epsilon": 0.5, "kappa_factor": 0.9, "solver": "newton"}
    rl = {"iterations": 3, "episodes": 20, "damping": 1.0}
    steps = rl["iterations"] * rl["episodes"] * 100
    in_python = best(lambda: optinf.rl.train(model, env=gymnasium.make("optinf/Pendulum-v0").unwrapped,
                                             weighter=weighter, rl=rl, max_steps=100), args.repeat)
    in_rust = best(lambda: optinf.rl.train(model, env={"type": "pendulum"}, weighter=weighter, rl=rl), args.repeat)
    print(f"train, pendulum, {steps} steps: Python environment {in_python:.3f} s, Rust environment "
          f"{in_rust:.3f} s; callback cost {(in_python - in_rust) / steps * 1e6:.1f} µs per step")


if __name__ == "__main__":
    main()
