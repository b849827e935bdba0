"""A benchmark, not a test: a sweep of short imitation jobs (the pendulum of
experiments/pendulum-imitation.json, one variant, many seeds) run by `optinf run --threads 1`,
by `optinf run --threads 2`, and by `optinf.ray.run` on a local Ray cluster of `--cpus` CPUs.
Prints JSON: the wall times, the speed-ups of Ray over each, and Ray's overhead per job in ms.

    python python/benchmarks/ray_sweep.py [--jobs 24] [--em-iterations 100] [--cpus 2] [--optinf PATH]

Ray's cluster start and its workers' first start are timed apart (`ray_init_s`, `ray_cold_s`);
the speed-ups use a warm run (`ray_warm_s`), as on a cluster that serves many runs.
`overhead_ms_per_job` is Ray's wall time beyond `optinf run --threads 2`'s, per job (the same
CPUs, the same jobs); `cpu_overhead_ms_per_job` is the CPU time beyond `--threads 1`'s, per job;
`noop_task_ms` is the wall time per task of as many empty Ray tasks (Ray's own round trip).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import subprocess
import tempfile
import time

import optinf

REPO = pathlib.Path(__file__).resolve().parents[2]


def sweep_spec(jobs: int, em_iterations: int) -> dict:
    spec = json.loads((REPO / "experiments" / "pendulum-imitation.json").read_text())
    for key in ("sweep", "quick"):
        spec.pop(key)
    spec.update(name="ray-sweep", seeds=jobs, evaluation=dict(spec["evaluation"], rollouts=20))
    # A fixed number of EM iterations (no early stop): jobs of about the same length.
    spec["model"]["em"] = {"iterations": em_iterations, "tolerance": 0.0}
    return spec


def _noop() -> None:
    return None


def timed(f) -> float:
    started = time.perf_counter()
    f()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=24)
    parser.add_argument("--em-iterations", type=int, default=100)
    parser.add_argument("--cpus", type=int, default=2)
    parser.add_argument("--optinf", default=shutil.which("optinf") or str(REPO / "target/release/optinf"))
    args = parser.parse_args()
    import ray

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        spec = tmp / "spec.json"
        spec.write_text(json.dumps(sweep_spec(args.jobs, args.em_iterations)))

        def cli(threads: int) -> float:
            out = tmp / f"cli-{threads}"
            cmd = [args.optinf, "run", str(spec), "--out", str(out), "--threads", str(threads)]
            return timed(lambda: subprocess.run(cmd, check=True, capture_output=True))

        cli1, cli2 = cli(1), cli(2)
        init = timed(lambda: ray.init(num_cpus=args.cpus, include_dashboard=False, logging_level="WARNING"))
        cold = timed(lambda: optinf.ray.run(spec, out=tmp / "ray-cold", progress=False))
        warm = timed(lambda: optinf.ray.run(spec, out=tmp / "ray-warm", progress=False))
        noop = ray.remote(_noop)
        noop_s = timed(lambda: ray.get([noop.remote() for _ in range(args.jobs)]))
        ray.shutdown()
        records = json.loads((tmp / "cli-1" / "summary.json").read_text())["jobs"]
    n = args.jobs
    print(
        json.dumps(
            {
                "jobs": n,
                "cpus": args.cpus,
                "mean_job_s": sum(r.get("seconds", 0.0) for r in records) / n,
                "optinf_run_threads_1_s": round(cli1, 3),
                "optinf_run_threads_2_s": round(cli2, 3),
                "ray_init_s": round(init, 3),
                "ray_cold_s": round(cold, 3),
                "ray_warm_s": round(warm, 3),
                "speedup_vs_threads_1": round(cli1 / warm, 2),
                "speedup_vs_threads_2": round(cli2 / warm, 2),
                "overhead_ms_per_job": round((warm - cli2) / n * 1000, 1),
                "cpu_overhead_ms_per_job": round((warm * args.cpus - cli1) / n * 1000, 1),
                "noop_task_ms": round(noop_s / n * 1000, 1),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
