"""Where the independent runs of a best-of-N GA fit execute.

``executor: local``: with ``workers == 1`` every run in this process, else a local
process pool (forkserver or spawn) of ``min(workers, runs)`` processes.
``executor: dask``: one Dask task per run (``pure=False``, ``retries=RETRIES``)
carrying its seed, the settings, the bounds and the objective, never the data; a
run lost for good fails the fit with an ApmError that counts the lost runs (a
best-of over the runs that came back would depend on the cluster's health).
``scheduler`` names a cluster; without one a ``LocalCluster`` of ``workers``
one-thread processes serves the fit, or every fit of a :func:`session`.

Each executor returns ``{run: (coef, mse, history, generations_run)}``; the caller
picks the best as for the in-process loop, so the executor never changes the
result (docs/ga.md, "Running the GA on a Dask cluster").
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from apm_cli.artefacts import pid_alive
from apm_cli.errors import ApmError, InputError
from apm_cli.ga.settings import GASettings, worker_count

# Re-runs of a task whose run raised an unexpected exception (a worker's
# death is handled by the scheduler, up to ``distributed.scheduler.allowed-failures``).
RETRIES = 3
# Seconds to wait for an existing scheduler to answer and to have a worker.
CONNECT_TIMEOUT_S = 30
# Unset for the workers of our LocalCluster (see _connect; README for external clusters).
TRIM_KEY = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"

Job = tuple  # (objective, lower, upper, settings, seed, run)
RunFn = Callable[[Job], tuple[int, tuple]]
Progress = Callable[[int, int, float, bool], None]

_sessions: list[tuple[str | None, Any]] = []  # (scheduler or None, distributed.Client)


def run_jobs(run_fn: RunFn, jobs: Sequence[Job], s: GASettings, mp_context,
             progress: Progress | None = None) -> dict[int, tuple]:
    """Run ``run_fn(job)`` for every job on the executor of ``s``; results by run index.

    ``run_fn`` must be a module-level function returning ``(run, result)`` with
    ``result = (coef, mse, history, generations_run)``.
    """
    if s.executor == "dask":
        client = _active_client(s.scheduler)
        if client is not None:
            return _run_dask(client, run_fn, jobs, progress)
        with session(s) as client:
            return _run_dask(client, run_fn, jobs, progress)
    return _run_pool(run_fn, jobs, s, mp_context, progress)


def _run_pool(run_fn, jobs, s, mp_context, progress):
    workers = min(worker_count(s.workers), len(jobs))
    results: dict[int, tuple] = {}
    pool = None
    try:
        with _signals_deferred():  # every worker is registered before Ctrl-C can unwind us
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp_context,
                                       initializer=_worker_init, initargs=(os.getpid(),))
            futures = [pool.submit(run_fn, job) for job in jobs]
        for future in as_completed(futures):
            r, out = future.result()
            results[r] = out
            if progress is not None:
                progress(r, out[3], out[1], True)
    except BrokenProcessPool:
        _stop_pool(pool)
        raise ApmError(
            f"executor local: {len(jobs) - len(results)} of {len(jobs)} GA runs lost: a "
            f"worker process died (out of memory?); rerun with fewer workers"
        ) from None
    except BaseException:  # Ctrl-C, SIGTERM, an error: do not wait for the other runs
        if pool is not None:
            _stop_pool(pool)
        raise
    pool.shutdown(wait=True)
    return results


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
_HANGUP = {signal.SIGHUP} if hasattr(signal, "SIGHUP") else set()


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM while the pool starts its workers, then deliver them: a
    worker started but not yet registered would not be killed, and would print its
    owner's clean-up as a traceback. (A signal mask would not do: Python runs the
    handlers in the main thread whichever thread the kernel chose.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {s: signal.getsignal(s) for s in _STOP_SIGNALS}
    for s, handler in previous.items():
        if handler not in (signal.SIG_IGN, None):
            signal.signal(s, lambda signum, frame: pending.append(signum))
    # A terminal's hangup reaches the whole process group: the helper processes started
    # here (the forkserver, multiprocessing's resource tracker) inherit a blocked SIGHUP,
    # so they outlive it and the owner cleans up; ours is delivered when unblocked.
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HANGUP)
    try:
        yield
    finally:
        for s, handler in previous.items():
            if handler is not None:
                signal.signal(s, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for s in pending[:1]:
            signal.raise_signal(s)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's workers now (``shutdown`` alone waits for the running runs)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for p in processes:
        with contextlib.suppress(Exception):
            p.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(timeout=5)


# --- Worker processes die with the process that started them -------------------------------

PARENT_POLL_S = 0.2
_PR_SET_PDEATHSIG = 1


def _worker_init(owner_pid: int) -> None:
    """Initializer of every local pool worker: no orphans, whatever kills the owner.

    The owner (the ``apm`` process) handles Ctrl-C and kills the workers itself, so
    they ignore SIGINT. On Linux the kernel sends SIGKILL when the worker's parent
    (the forkserver) exits; a daemon thread also exits the worker as soon as the
    owner is gone (killed with SIGKILL, it cannot clean up after itself).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    parent = os.getppid()
    threading.Thread(target=_watch_owner, args=(owner_pid, parent), daemon=True,
                     name="apm-owner-watch").start()


def _watch_owner(owner_pid: int, parent_pid: int) -> None:
    while pid_alive(owner_pid) and os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


# --- Dask ----------------------------------------------------------------------------------


@contextlib.contextmanager
def session(settings: GASettings | None = None, *, scheduler: str | None = None,
            workers: int | None = None) -> Iterator[Any]:
    """One Dask client shared by every fit inside the ``with`` block.

    With ``settings`` the executor, scheduler and workers are taken from them,
    and the block is a no-op (yields None) for ``executor: local``.  Without,
    ``scheduler`` and ``workers`` are used as given.  Fits whose
    ``settings.scheduler`` equals the session's use its client; on leaving,
    the client (and the local cluster it started, if any) is closed.
    """
    if settings is not None:
        if settings.executor != "dask":
            yield None
            return
        scheduler, workers = settings.scheduler, settings.workers
    client, cluster = _connect(scheduler, workers)
    _sessions.append((scheduler, client))
    try:
        yield client
    finally:
        _sessions.remove((scheduler, client))
        client.close()
        if cluster is not None:
            cluster.close()


def _active_client(scheduler: str | None):
    for key, client in reversed(_sessions):
        if key == scheduler:
            return client
    return None


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(
            "executor dask needs the dask extra: pip install 'apm-cli[dask]' "
            "(dask[distributed]>=2024.1), or use executor local"
        ) from None
    return distributed


def _connect(scheduler: str | None, workers: int | None):
    """A client of ``scheduler``, or of a new local cluster; returns (client, cluster)."""
    distributed = _import_distributed()
    if scheduler is None:
        import dask

        n_workers = worker_count(workers)
        # Dask's default MALLOC_TRIM_THRESHOLD_ for worker processes switches off
        # glibc's adaptive mmap threshold: every population-sized temporary is then
        # mmapped and unmapped, and a paper-profile generation runs ~3x slower.
        with dask.config.set({TRIM_KEY: None}):
            cluster = distributed.LocalCluster(
                n_workers=n_workers, threads_per_worker=1, processes=True,
                dashboard_address=":0",
            )
        try:
            return distributed.Client(cluster), cluster
        except BaseException:
            cluster.close()
            raise
    try:
        client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ApmError(
            f"executor dask: cannot reach the Dask scheduler at {scheduler!r} ({exc}); start "
            f"one with `dask scheduler` and `dask worker {scheduler}`, or leave scheduler "
            f"unset for a local cluster"
        ) from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError):
        client.close()
        raise ApmError(
            f"executor dask: the Dask scheduler at {scheduler!r} has no workers after "
            f"{CONNECT_TIMEOUT_S} s; start some with `dask worker {scheduler}`"
        ) from None
    return client, None


class _TaskError:
    """An ApmError raised inside a task, returned as a value so that Dask does
    not retry a run that would fail again the same way."""

    def __init__(self, exc: ApmError):
        self.exc = exc


def _task(run_fn: RunFn, job: Job):
    """The Dask task of one run (module-level, so workers import it by name)."""
    try:
        return run_fn(job)
    except ApmError as exc:
        return _TaskError(exc)


def _run_dask(client, run_fn, jobs, progress):
    distributed = _import_distributed()
    tag = uuid.uuid4().hex[:12]
    futures = {
        client.submit(_task, run_fn, job, key=f"apm-ga-run-{job[-1]:03d}-{tag}",
                      retries=RETRIES, pure=False): job[-1]
        for job in jobs
    }
    results: dict[int, tuple] = {}
    lost: dict[int, BaseException | str] = {}
    try:
        for future in distributed.as_completed(list(futures)):
            r = futures[future]
            if future.status != "finished":
                try:
                    future.result()
                    lost[r] = f"task {future.status}"
                except BaseException as exc:  # KilledWorker, CancelledError, the run's own error
                    lost[r] = exc
                continue
            value = future.result()
            if isinstance(value, _TaskError):
                raise value.exc
            run, out = value
            results[run] = out
            if progress is not None:
                progress(run, out[3], out[1], True)
    finally:
        client.cancel([f for f in futures if not f.done()])
    for r in futures.values():
        if r not in results and r not in lost:
            lost[r] = "no result came back"
    if lost:
        first = min(lost)
        why = lost[first]
        why = why if isinstance(why, str) else f"{type(why).__name__}: {why}"
        raise ApmError(
            f"executor dask: {len(lost)} of {len(jobs)} GA runs lost (run {first}: {why}); "
            f"no best-of is taken over the rest. Check the Dask workers' logs and memory, "
            f"or rerun with executor local"
        )
    return results
