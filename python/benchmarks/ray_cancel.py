"""How often Ray's cancel misses a task, and whether `optinf.ray._cancel` (which sends it again
each second) catches those: a benchmark, not a test (run it on a loaded machine to see misses).

Each round submits 6 tasks to a local 2-CPU cluster: the first returns at once, the others sleep
for a minute in short steps. As soon as the first has returned, the other five are cancelled;
Ray has just handed the next task to the freed worker, which is the moment a cancel can miss.
A round is "missed" when some task is still running 10 s after the cancel.

Usage: python python/benchmarks/ray_cancel.py [--rounds 60] [--mode once|repeat]
  once:   one ray.cancel per task (what optinf.ray did before)
  repeat: optinf.ray._cancel (again each second; force after its grace period)
Measured 2026-12-18 on the project's 2-core VM with three busy loops beside it, with the first
version of this script (its repeat mode a loop that re-sent the cancel each second, as `_cancel`
does before its force): once missed 2 of 60 rounds, repeat 0 of 60.
"""

import argparse
import time

import ray

import optinf.ray


def stall(i: int) -> int:
    if i == 0:
        return i
    for _ in range(1200):
        time.sleep(0.05)
    return i


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=60)
    parser.add_argument("--mode", choices=["once", "repeat"], default="once")
    args = parser.parse_args()
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    task = ray.remote(stall).options(max_retries=0)
    missed = 0
    for r in range(args.rounds):
        refs = [task.remote(i) for i in range(6)]
        ray.get(refs[0])
        rest = refs[1:]
        start = time.monotonic()
        if args.mode == "once":
            for ref in rest:
                ray.cancel(ref)
        else:
            optinf.ray._cancel(ray, rest, grace=30.0)
        _, pending = ray.wait(rest, num_returns=len(rest), timeout=max(0.0, 10 - (time.monotonic() - start)))
        if pending:
            missed += 1
            ray.wait(rest, num_returns=len(rest), timeout=120)
        while ray.available_resources().get("CPU", 0) < 2:
            time.sleep(0.05)
        print(f"round {r}: {'missed' if pending else 'ok'} ({time.monotonic() - start:.2f} s)", flush=True)
    print(f"{args.mode}: {missed} of {args.rounds} rounds missed a task")
    ray.shutdown()


if __name__ == "__main__":
    main()
