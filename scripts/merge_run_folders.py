#!/usr/bin/env python3
"""Merges run folders of sub-specs into one run folder of the full spec, for tables and plots.

A long sweep can be run as several processes (or on several machines), each over a sub-spec that
keeps only some values of the full spec's sweeps or some of its seeds. A job's records depend only on
its variant and seed, so the jobs of the sub-specs are jobs of the full spec. This script copies
their job records, models and rollouts into OUT with the full spec as OUT/spec.json, refusing any
job whose variant the full spec does not have and any job two sources both hold with different
content. OUT then reads as an unfinished run of the full spec: `scripts/paper-report --tables-only`
and `optinf plot OUT` (learning curves) work on it.

    scripts/merge_run_folders.py experiments/pendulum-rl-10-seeds.json OUT RUN_A RUN_B ...

Nothing in OUT is overwritten: OUT must not exist yet. Python 3 standard library only.
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

PARTS = ("jobs", "models", "rollouts")


def variants(spec):
    """The full spec's variant names: the sweeps' labels joined as `name-label_name-label`."""
    names = [""]
    for sweep in spec.get("sweep") or []:
        labels = sweep.get("labels") or [
            v if isinstance(v, str) else json.dumps(v, separators=(",", ":")) for v in sweep["values"]
        ]
        names = [
            (n + "_" if n else "") + f"{sweep['name']}-{label}" for n in names for label in labels
        ]
    return set(names)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="the full experiment spec")
    ap.add_argument("out", help="the merged run folder (must not exist)")
    ap.add_argument("runs", nargs="+", help="run folders of sub-specs")
    args = ap.parse_args()
    spec = json.loads(Path(args.spec).read_text())
    out = Path(args.out)
    if out.exists():
        sys.exit(f"{out}: exists; give a new folder (nothing is overwritten)")
    known = variants(spec)
    copies = {}
    for run in map(Path, args.runs):
        if not (run / "spec.json").is_file():
            sys.exit(f"{run}: not a run folder (it has no spec.json); give the --out folder of `optinf run`")
        sub = json.loads((run / "spec.json").read_text())
        if sub.get("name") != spec.get("name"):
            sys.exit(f"{run}: its spec is `{sub.get('name')}`, not `{spec.get('name')}`")
        for part in PARTS:
            for f in sorted((run / part).glob("*/seed-*.json")):
                variant = f.parent.name
                if variant not in known:
                    sys.exit(f"{f}: variant `{variant}` is not one of the full spec's ({len(known)} variants)")
                rel = Path(part) / variant / f.name
                if rel in copies and copies[rel].read_bytes() != f.read_bytes():
                    sys.exit(f"{f}: differs from {copies[rel]}, the same job of another run")
                copies[rel] = f
    for rel, src in sorted(copies.items()):
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, out / rel)
    (out / "spec.json").write_text(json.dumps(spec, indent=2) + "\n")
    # The learning curves' lines of metrics.jsonl, as a finished RL run writes them (one line per
    # iteration, with its event, variant and seed), so that `optinf plot OUT` draws them. The
    # evaluation lines are left to `optinf run`, which writes them when the run is finished.
    lines = []
    for rel in sorted(r for r in copies if r.parts[0] == "jobs"):
        record = json.loads(copies[rel].read_text())
        for it in record.get("iterations") or []:
            lines.append({**it, "event": "rl_iteration", "variant": record["variant"], "seed": record["seed"]})
    if lines:
        (out / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    jobs = sum(1 for rel in copies if rel.parts[0] == "jobs")
    print(f"{out}: {jobs} jobs of {spec.get('name')} from {len(args.runs)} run folders")


if __name__ == "__main__":
    main()
