"""Experiments from Python: optinf.run gives the summary that optinf run writes."""

import json

from conftest import REPO

import optinf


def test_run_quick_pendulum_imitation(tmp_path):
    out = tmp_path / "run"
    summary = optinf.run(REPO / "experiments" / "pendulum-imitation.json", out=out, quick=True, progress=False)
    on_disk = json.loads((out / "summary.json").read_text())
    assert summary["folder"] == str(out)
    assert {k: v for k, v in summary.items() if k != "folder"} == on_disk
    assert summary["jobs"] and (out / "spec.json").exists()


def test_list_kinds_has_every_family():
    kinds = optinf.list_kinds()
    families = {k["family"] for k in kinds}
    assert {"feature map", "activation", "termination", "sub_policy", "environment", "weighter"} <= families
    assert {"kind": "hireps", "family": "weighter"}.items() <= next(k for k in kinds if k["kind"] == "hireps").items()


def test_ctrl_c_stops_a_run_between_jobs_and_the_folder_resumes(tmp_path):
    import os
    import signal
    import threading
    import time

    # Forty short imitation jobs; the Ctrl-C comes as soon as the first record is saved, so
    # that it lands in the middle of the run however fast the machine is.
    spec = json.loads((REPO / "experiments" / "pendulum-imitation.json").read_text())
    spec.pop("sweep")
    spec.pop("quick")
    spec["seeds"] = 40
    spec["evaluation"]["rollouts"] = 20
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / "run"
    stop = threading.Event()

    def interrupt_after_first_record():
        while not stop.is_set():
            if (out / "jobs").exists() and any((out / "jobs").rglob("*.json")):
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.005)

    watcher = threading.Thread(target=interrupt_after_first_record)
    watcher.start()
    try:
        optinf.run(path, out=out, progress=False)
        interrupted = False
    except KeyboardInterrupt:
        interrupted = True
    stop.set()
    watcher.join()
    assert interrupted, "the run finished before the Ctrl-C arrived"
    # The run stops after the jobs in flight (one per thread), not after every job.
    done = len(list((out / "jobs").rglob("*.json")))
    assert done < 40 // 2, done
    summary = optinf.run(path, out=out, resume=True, progress=False)
    assert len(summary["jobs"]) == 40
