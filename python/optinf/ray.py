"""Experiments on a Ray cluster: :func:`run` runs an experiment spec as ``optinf run`` does, but
each job (one variant and seed) as a Ray task, on as many machines as the cluster has.

The driver (the process that calls :func:`run`) prepares the experiment, owns the run folder —
on the driver's disk, written only by it — and saves each job's record as it arrives; the
workers only compute. Workers need no shared file system: the spec (after the quick patch) and
the text of its data files travel to them through Ray's object store, and the records come
back the same way. Plugin libraries are code: they must be installed at the same path on every
worker (a worker that lacks one fails its jobs with a :class:`~optinf.PluginError` naming the
worker and the path).

The run folder is the same bytes as ``optinf run``'s for the same spec (wall-clock fields
aside), whatever the number of workers: the jobs are deterministic in their seed, and the
folder is derived from their records by the same code.

Ray is imported when :func:`run` is called, so ``import optinf`` works without it; install it
with ``pip install 'optinf[ray]'``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from ._optinf import Error, RawDriver
from ._plugins import plugin_paths

__all__ = ["JobsFailed", "run"]

# Seconds a cancelled task may take to end before its worker is stopped (see `_cancel`).
_CANCEL_GRACE = 10.0


class JobsFailed(Error):
    """Some jobs of a run failed; the records of the others are saved in the run folder.

    ``failures`` maps each failed job's id to its exception (optinf's typed exception when the
    job raised one, else Ray's); ``folder`` is the run folder, ready for ``resume=True``."""

    def __init__(self, message: str, failures: dict[str, BaseException], folder: str) -> None:
        super().__init__(message)
        self.failures = failures
        self.folder = folder


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("optinf.ray needs Ray: pip install 'optinf[ray]' (or pip install ray)") from e
    return ray


def _work(payload: str, job_id: str, before_job: Callable[[str], None] | None) -> str:
    """The task: job ``job_id`` of ``payload`` on this worker, its record as JSON text."""
    from ._optinf import run_job

    if before_job is not None:
        before_job(job_id)
    return run_job(payload, job_id)


def _cause(ray: Any, err: BaseException) -> BaseException:
    """The exception a task raised (optinf's typed one), or Ray's own (a worker or node lost)."""
    if isinstance(err, ray.exceptions.RayTaskError) and err.cause is not None:
        return err.cause
    return err


def _message(job_id: str, err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    return text if text.startswith(f"job {job_id}") else f"job {job_id}: {text}"


def run(
    spec_path: Any,
    out: Any | None = None,
    address: str | None = None,
    quick: bool = False,
    resources_per_job: dict[str, Any] | None = None,
    resume: bool = False,
    plugins: Sequence[Any] = (),
    progress: bool = True,
    force: bool = False,
    max_retries: int = 3,
    _before_job: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Runs the experiment spec at ``spec_path`` on a Ray cluster into a run folder and gives
    its summary (``summary.json``) with the folder under ``"folder"``, as :func:`optinf.run`.

    ``address``: the cluster to connect to (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``);
    ``None`` is Ray's default (``RAY_ADDRESS`` when set, else a local cluster started for the
    run and stopped after it). A process already connected to a cluster (``ray.init`` was
    called) runs on that one, whatever ``address`` says, and stays connected. ``out``: the run
    folder on the driver's disk (default ``runs/<name>-<timestamp>``); ``force`` reuses an
    existing one. ``quick``: apply the
    spec's quick patch. ``resources_per_job``: the Ray resources of each job's task, as
    ``ray.remote`` takes them (default ``{"num_cpus": 1}``; e.g. ``{"num_cpus": 2,
    "memory": 2**30}`` or ``{"resources": {"big": 1}}``). ``resume``: continue the run in ``out``,
    running only the jobs that have no record yet. ``plugins``: plugin libraries to load besides
    the spec's own (at the same path on every worker). ``progress``: print each finished job
    on stderr. ``max_retries``: how often Ray retries a job whose worker died (a job that raises
    an error is not retried: it would fail again).

    One task per pending job; each record is saved as it arrives. A job that fails is reported
    and the others finish; then :class:`JobsFailed` names every failed job with its message,
    and ``resume=True`` after fixing the cause runs only those. Ctrl-C cancels the outstanding
    tasks (a task still running 10 s later has its worker stopped), waits for them to end and
    raises ``KeyboardInterrupt``, leaving a folder to resume. An RL job runs on its
    worker without a checkpoint file: a retried or resumed RL job starts again from its first
    iteration (``optinf run --resume`` continues one from its last iteration instead).
    """
    ray = _import_ray()
    driver = RawDriver(
        os.fspath(spec_path),
        None if out is None else os.fspath(out),
        quick,
        force,
        resume,
        plugin_paths(plugins),
    )
    folder = driver.folder
    pending = driver.pending()
    total = len(driver.job_ids())
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if progress else (lambda text: None)
    for name, path, sha in driver.plugins():
        say(f"loaded plugin `{name}` from {path} (sha256 {sha}); the workers load it from the same path")
    started_here = False
    if pending and not ray.is_initialized():
        ray.init(address=address, logging_level="WARNING", log_to_driver=progress)
        started_here = True
    try:
        failures = _run_pending(ray, driver, pending, total, resources_per_job, max_retries, _before_job, say)
    except KeyboardInterrupt:
        say(f"interrupted: the finished jobs are saved in {folder}; resume with resume=True and out={folder!r}")
        raise
    finally:
        if started_here:
            ray.shutdown()
    if failures:
        listed = "; ".join(_message(i, failures[i]) for i in sorted(failures))
        raise JobsFailed(
            f"{spec_path}: run {folder}: {len(failures)} of {total} jobs failed ({listed}); the records of the "
            f"others are saved — fix the cause and resume with optinf.ray.run({os.fspath(spec_path)!r}, "
            f"out={folder!r}, resume=True)",
            failures,
            folder,
        )
    summary_json, _plots = driver.finish()
    summary = json.loads(summary_json)
    if isinstance(summary, dict):
        summary.setdefault("folder", folder)
    return summary


def _run_pending(
    ray: Any,
    driver: RawDriver,
    pending: list[str],
    total: int,
    resources_per_job: dict[str, Any] | None,
    max_retries: int,
    before_job: Callable[[str], None] | None,
    say: Callable[[str], None],
) -> dict[str, BaseException]:
    """Submits one task per pending job and saves each record as it arrives; gives the failed
    jobs' exceptions. On Ctrl-C (or any error of the driver's), cancels the outstanding tasks."""
    if not pending:
        return {}
    options = dict(resources_per_job or {"num_cpus": 1})
    task = ray.remote(_work).options(max_retries=max_retries, retry_exceptions=False, **options)
    payload = ray.put(driver.payload())
    outstanding = {task.remote(payload, job_id, before_job): job_id for job_id in pending}
    done = total - len(pending)
    failures: dict[str, BaseException] = {}
    try:
        while outstanding:
            # A timeout, so that Ctrl-C reaches this loop while the tasks run.
            ready, _ = ray.wait(list(outstanding), num_returns=1, timeout=0.5)
            for ref in ready:
                job_id = outstanding.pop(ref)
                done += 1
                try:
                    record = ray.get(ref)
                except ray.exceptions.RayError as e:
                    failures[job_id] = _cause(ray, e)
                    say(f"job {job_id} failed ({done}/{total}): {failures[job_id]}")
                    continue
                for warning in driver.save(job_id, record):
                    say(f"warning (job {job_id}): {warning}")
                say(f"job {job_id} done ({done}/{total})")
    except BaseException:  # Ctrl-C, or a record the driver could not save: stop the rest
        _cancel(ray, list(outstanding))
        raise
    return failures


def _cancel(ray: Any, refs: list[Any], grace: float = _CANCEL_GRACE) -> None:
    """Cancels the tasks of ``refs`` and waits until every one has ended.

    A cancel reaches a task that runs (it raises ``KeyboardInterrupt`` there, and the job stops
    after its current iteration) or one that waits in a queue. But a task that is being handed to
    its worker at that moment is in neither place: the worker answers that it has no such task,
    and Ray does not try again, so the task runs to its end (measured: 2 of 60 rounds on a
    loaded 2-core machine). Hence the cancel is sent again each second to the tasks that have not
    ended (``python/benchmarks/ray_cancel.py`` measures both). From ``grace`` seconds on (an
    iteration longer than that, or a worker deaf to the interrupt: one started from a process
    that ignored SIGINT, as a shell's background job does), the cancel is sent with
    ``force=True``, which stops the worker. Ray drops a
    cancel while the previous one for the same task awaits its answer, so each one is sent a
    second after the last. After twice ``grace`` seconds it stops waiting."""
    for ref in refs:
        ray.cancel(ref)
    start = time.monotonic()
    pending = refs
    while pending and time.monotonic() - start < 2 * grace:
        _, pending = ray.wait(pending, num_returns=len(pending), timeout=1.0)
        force = time.monotonic() - start >= grace
        for ref in pending:
            ray.cancel(ref, force=force)
