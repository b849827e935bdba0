"""optinf.ray.run on a local Ray cluster (2 CPUs, started once for this module): the run folder is
the bytes of `optinf run`'s (wall-clock fields aside), a worker killed in a job is retried with
the same results, a failed job is reported while the others finish and a resume completes the
folder, and a plugin missing on a worker names the worker and the path."""

import json
import os
import pathlib
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from conftest import REPO

import optinf

ray = pytest.importorskip("ray")

PENDULUM = REPO / "experiments" / "pendulum-imitation.json"
GRID = REPO / "experiments" / "grid-worlds.json"

# The only fields that differ between two runs of one spec: the wall-clock times.
_WALL = re.compile(rb'"(seconds|wall_seconds)":\s*-?[0-9][0-9.eE+-]*')
_WALL_MD = re.compile(rb"Wall time: [0-9.]+ s")


@pytest.fixture(scope="module")
def cluster():
    """A local Ray cluster with 2 CPUs (CI's machine has 2 cores)."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    yield
    ray.shutdown()


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _masked(path):
    data = path.read_bytes()
    return _WALL_MD.sub(b"Wall time: _ s", _WALL.sub(rb'"\1": _', data))


def assert_same_folder(a, b):
    """Every file of two run folders, byte for byte, the wall-clock values masked."""
    a, b = pathlib.Path(a), pathlib.Path(b)
    files = _files(a)
    assert files == _files(b)
    assert any(f.startswith("models/") for f in files) and any(f.startswith("jobs/") for f in files)
    for f in files:
        assert _masked(a / f) == _masked(b / f), f


def cli_run(optinf_bin, spec, out, *args):
    subprocess.run([optinf_bin, "run", str(spec), "--out", str(out), *args], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def pendulum_cli(tmp_path_factory, optinf_bin):
    """`optinf run --quick` of pendulum-imitation, the reference folder."""
    return cli_run(optinf_bin, PENDULUM, tmp_path_factory.mktemp("cli") / "pendulum", "--quick")


def test_import_optinf_does_not_import_ray():
    code = "import sys, optinf; assert 'ray' not in sys.modules; import optinf.ray; assert 'ray' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_quick_pendulum_imitation_equals_optinf_run(cluster, tmp_path, pendulum_cli):
    summary = optinf.ray.run(PENDULUM, out=tmp_path / "ray", quick=True, progress=False)
    assert summary["folder"] == str(tmp_path / "ray")
    assert len(summary["jobs"]) == 6
    assert_same_folder(pendulum_cli, tmp_path / "ray")
    # The comparison can fail: a folder of another seed's job differs.
    other = tmp_path / "other"
    shutil.copytree(tmp_path / "ray", other)
    shutil.copy(other / "models/options-3/seed-1.json", other / "models/options-3/seed-0.json")
    with pytest.raises(AssertionError):
        assert_same_folder(pendulum_cli, other)


@pytest.fixture(scope="module")
def grid_cli(tmp_path_factory, optinf_bin):
    """`optinf run --quick` of grid-worlds (12 RL jobs), the reference folder."""
    return cli_run(optinf_bin, GRID, tmp_path_factory.mktemp("cli") / "grid", "--quick")


def test_quick_grid_worlds_equals_optinf_run(cluster, tmp_path, grid_cli):
    ray_folder = tmp_path / "ray"
    optinf.ray.run(GRID, out=ray_folder, quick=True, progress=False)
    assert len(list((ray_folder / "jobs").rglob("*.json"))) == 12
    assert_same_folder(grid_cli, ray_folder)


def _stall_all_but(quick_job):
    """A hook that holds every job but `quick_job` for a minute before it starts."""

    def hook(job_id):
        # Short sleeps: Ray's cancel raises KeyboardInterrupt between them, as it does in a
        # job between iterations (a single long sleep would not see it).
        for _ in range(1200 if job_id != quick_job else 0):
            time.sleep(0.05)

    return hook


def _wait_for_free_cpus(since, seconds):
    while ray.available_resources().get("CPU", 0) < 2:
        assert time.monotonic() - since < seconds, ray.available_resources()
        time.sleep(0.1)


def test_ctrl_c_cancels_the_tasks_and_leaves_a_folder_to_resume(cluster, tmp_path, pendulum_cli):
    out = tmp_path / "ray"

    def interrupt_after_the_first_record():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((out / "jobs").rglob("*.json")):
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=interrupt_after_the_first_record, daemon=True)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        optinf.ray.run(PENDULUM, out=out, quick=True, progress=False, _before_job=_stall_all_but("options-3/seed-0"))
    interrupted = time.monotonic()
    timer.join()
    assert [p.name for p in (out / "jobs").rglob("*.json")] == ["seed-0.json"]
    assert not (out / "summary.json").exists()
    # The outstanding tasks are cancelled: the CPUs are free long before the stalled jobs end.
    _wait_for_free_cpus(interrupted, 15)
    optinf.ray.run(PENDULUM, out=out, quick=True, resume=True, progress=False)
    assert_same_folder(pendulum_cli, out)


def _wait_for(path, seconds):
    deadline = time.monotonic() + seconds
    while not os.path.exists(path):
        assert time.monotonic() < deadline, f"{path} not written in {seconds} s"
        time.sleep(0.05)


def _mark_start(marker):
    """A hook that writes `marker` when its job starts."""

    def hook(job_id):
        open(marker, "w").close()

    return hook


def test_a_cancelled_task_stops_its_job_between_iterations(cluster, tmp_path):
    spec = json.loads(PENDULUM.read_text())
    spec["model"]["em"] = {"iterations": 1000000, "tolerance": 0.0}  # hours, unless stopped
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    driver = optinf._optinf.RawDriver(str(tmp_path / "spec.json"), str(tmp_path / "run"), True)
    task = ray.remote(optinf.ray._work).options(max_retries=0)
    started = tmp_path / "started"
    ref = task.remote(driver.payload(), "options-3/seed-0", _mark_start(str(started)))
    _wait_for(started, 60)
    time.sleep(1)  # the job is in its EM loop
    cancelled = time.monotonic()
    # The job itself stops (its EM loop sees the interrupt): long before the 30 s after which
    # `_cancel` would stop the worker.
    optinf.ray._cancel(ray, [ref], grace=30)
    assert time.monotonic() - cancelled < 15
    with pytest.raises((ray.exceptions.TaskCancelledError, ray.exceptions.RayTaskError)):
        ray.get(ref, timeout=30)
    _wait_for_free_cpus(cancelled, 15)


def _interruptible_sleeper(started, deaf, seconds=120):
    """A task that writes `started`, then sleeps in short steps for `seconds`; it catches the
    first `deaf` KeyboardInterrupts (writing `started`.missed-N for each), as a task that a
    cancel missed would go on running."""

    def sleeper():
        open(started, "w").close()
        missed = 0
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                time.sleep(0.05)
            except KeyboardInterrupt:
                if missed >= deaf:
                    raise
                missed += 1
                open(f"{started}.missed-{missed}", "w").close()
        return "ran to its end"

    return sleeper


def test_a_cancel_that_misses_its_task_is_sent_again(cluster, tmp_path):
    started = tmp_path / "started"
    ref = ray.remote(_interruptible_sleeper(str(started), deaf=1)).options(max_retries=0).remote()
    _wait_for(started, 60)
    cancelled = time.monotonic()
    optinf.ray._cancel(ray, [ref], grace=30)
    # The first cancel had no effect; the second, a second later, stopped the task (not the
    # fallback at 30 s).
    assert (tmp_path / "started.missed-1").exists()
    assert time.monotonic() - cancelled < 15
    with pytest.raises(ray.exceptions.TaskCancelledError):
        ray.get(ref, timeout=30)
    _wait_for_free_cpus(cancelled, 15)


def test_a_task_deaf_to_cancel_has_its_worker_stopped(cluster, tmp_path):
    started = tmp_path / "started"
    ref = ray.remote(_interruptible_sleeper(str(started), deaf=10**6)).options(max_retries=0).remote()
    _wait_for(started, 60)
    cancelled = time.monotonic()
    optinf.ray._cancel(ray, [ref], grace=3)
    assert (tmp_path / "started.missed-1").exists()
    assert time.monotonic() - cancelled < 15  # it would run for 120 s
    with pytest.raises(ray.exceptions.RayError):
        ray.get(ref, timeout=30)
    _wait_for_free_cpus(cancelled, 15)


def test_one_worker_gives_the_folder_of_two(cluster, tmp_path, pendulum_cli):
    # Each job asks for both CPUs: the tasks run one at a time.
    optinf.ray.run(PENDULUM, out=tmp_path / "one", quick=True, progress=False, resources_per_job={"num_cpus": 2})
    assert_same_folder(pendulum_cli, tmp_path / "one")


def _kill_worker_once(marker, victim):
    """A hook that ends its worker process (as a crash would) on the first try of job `victim`."""

    def hook(job_id):
        if job_id == victim and not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)

    return hook


def test_a_killed_worker_is_retried_and_the_results_are_unchanged(cluster, tmp_path, pendulum_cli):
    marker = tmp_path / "killed"
    optinf.ray.run(
        PENDULUM,
        out=tmp_path / "ray",
        quick=True,
        progress=False,
        _before_job=_kill_worker_once(str(marker), "options-3/seed-1"),
    )
    assert marker.exists()  # the worker did die in that job
    assert_same_folder(pendulum_cli, tmp_path / "ray")


def _data_sweep_spec(tmp_path, data_file):
    """A small imitation experiment whose second variant reads its demonstrations from a file."""
    spec = json.loads(PENDULUM.read_text())
    spec.pop("quick")
    spec.update(name="data-sweep", seeds=2, evaluation=dict(spec["evaluation"], rollouts=2))
    spec["model"].update(options=2, em={"iterations": 5, "tolerance": 1e-6})
    spec["data"] = {"type": "demonstrator", "episodes": 3}
    spec["sweep"] = {
        "name": "data",
        "path": "/data",
        "values": [{"type": "demonstrator", "episodes": 3}, {"type": "file", "path": str(data_file)}],
        "labels": ["demonstrator", "file"],
    }
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


def test_a_failed_job_is_reported_the_others_finish_and_a_resume_completes(cluster, tmp_path, optinf_bin):
    data_file = tmp_path / "demos.json"
    good = optinf.record_demonstrations({"type": "pendulum"}, episodes=3, seed=0)
    good.save(data_file)
    doc = json.loads(data_file.read_text())
    doc["trajectories"][1]["actions"].pop()  # one action short: a data error in that file's jobs
    data_file.write_text(json.dumps(doc))
    spec = _data_sweep_spec(tmp_path, data_file)
    out = tmp_path / "ray"
    with pytest.raises(optinf.ray.JobsFailed) as failed:
        optinf.ray.run(spec, out=out, progress=False)
    err = failed.value
    assert sorted(err.failures) == ["data-file/seed-0", "data-file/seed-1"]
    for job_id, cause in err.failures.items():
        assert isinstance(cause, optinf.DataError), cause
        assert str(data_file) in str(cause)
        assert f"job {job_id}" in str(err)
    assert "2 of 4 jobs failed" in str(err) and err.folder == str(out)
    # The other variant's jobs finished and are saved; the folder has no summary yet.
    assert sorted(p.name for p in (out / "jobs/data-demonstrator").iterdir()) == ["seed-0.json", "seed-1.json"]
    assert (out / "models/data-demonstrator/seed-1.json").is_file()
    assert not (out / "summary.json").exists() and not (out / "jobs/data-file").exists()
    # The cause fixed, a resume runs only the failed jobs and completes the folder.
    good.save(data_file, overwrite=True)
    kept = (out / "jobs/data-demonstrator/seed-0.json").read_bytes()
    summary = optinf.ray.run(spec, out=out, resume=True, progress=False)
    assert len(summary["jobs"]) == 4
    assert (out / "jobs/data-demonstrator/seed-0.json").read_bytes() == kept
    assert_same_folder(cli_run(optinf_bin, spec, tmp_path / "cli"), out)


def test_a_plugin_missing_on_a_worker_names_the_worker_and_the_path(cluster, tmp_path, squashed_gaussian):
    spec = json.loads((REPO / "experiments" / "pendulum-imitation-plugin.json").read_text())
    spec["plugins"] = [str(squashed_gaussian)]
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    driver = optinf._optinf.RawDriver(str(tmp_path / "spec.json"), str(tmp_path / "run"), True)
    job = driver.pending()[0]
    # The same payload, as a worker on which the library lives elsewhere receives it. (The
    # driver keeps the real path: a plugin name stays bound to the path it was first loaded from
    # in this process.)
    missing = tmp_path / "not-installed" / squashed_gaussian.name
    payload = json.loads(driver.payload())
    assert payload["spec"]["plugins"] == [str(squashed_gaussian.resolve())]
    payload["spec"]["plugins"] = [str(missing)]
    task = ray.remote(optinf.ray._work).options(max_retries=0)  # the task optinf.ray.run submits
    with pytest.raises(ray.exceptions.RayTaskError) as failed:
        ray.get(task.remote(json.dumps(payload), job, None))
    cause = failed.value.cause
    assert isinstance(cause, optinf.PluginError), cause
    assert str(missing) in str(cause) and socket.gethostname() in str(cause)
    # With the library where the payload names it, the same task runs the job.
    record = json.loads(ray.get(task.remote(driver.payload(), job, None)))
    assert record["kind"] == "imitation" and record["model"]["sub_policy"][0]["type"] == "bounded/squashed_gaussian"
