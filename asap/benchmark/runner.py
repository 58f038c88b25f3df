"""Running many independent jobs, in this process or on a Dask cluster, with results in job order.

The benchmark is thousands of closed-loop runs, each seeded by its task and
sensing condition, so each run is a pure function of its arguments and they
can go anywhere. :func:`map_jobs` (one batch) and :class:`Runner` (several
batches on one cluster) apply a function to every job and return the results
in the order of the jobs, whatever order they finish in:

* ``workers=1`` and no scheduler: a plain loop in this process; Dask is not
  imported (nor needed);
* otherwise a Dask ``distributed.Client``: on a ``LocalCluster`` of ``workers``
  single-threaded worker processes that the runner starts and closes, or on an
  existing cluster given by its scheduler's address, which is left running.

Jobs are sent in chunks of a few (:func:`chunk_size`) so that the scheduler's
cost per task stays small against runs of 0.1-1 s, while every worker still
gets several chunks to balance the load. A job that raises, or whose worker
dies, stops the batch with a :class:`JobError` that names the job. Progress
(jobs done, elapsed time, time left) goes to stderr.

Identical results in every process need the same floating-point kernels:
worker processes run with one BLAS thread (``OMP_NUM_THREADS``,
``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` = 1, set before they import
NumPy, as Dask's nanny does by default), and every chunk reports its worker's
Python, NumPy and SciPy versions and those variables
(:func:`worker_environment`), collected in :attr:`Runner.environments`.
"""

from __future__ import annotations

import os
import platform
import socket
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from typing import Any, TextIO

__all__ = [
    "BLAS_THREAD_VARIABLES",
    "CHUNKS_PER_THREAD",
    "MAX_CHUNK",
    "WORKER_TIMEOUT",
    "JobError",
    "Runner",
    "chunk_size",
    "map_jobs",
    "worker_environment",
]

#: Environment variables that set the number of BLAS/OpenMP threads; 1 in the runner's workers.
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: At most this many jobs in one Dask task ...
MAX_CHUNK = 8
#: ... and, below that, at least this many tasks per worker thread.
CHUNKS_PER_THREAD = 4
#: Seconds to wait for a first worker on an existing cluster before giving up.
WORKER_TIMEOUT = 60.0


class JobError(RuntimeError):
    """A job raised an exception, or the worker running it died.

    Attributes
    ----------
    index : int
        Position of the job in the list given to :meth:`Runner.map` (for a
        worker that died, the first job of the chunk it was running).
    job : str
        A short description of the job (its ``repr``, cut).
    error : str
        The exception, as ``"TypeName: message"``.
    """

    def __init__(self, index: int, job: str, error: str):
        super().__init__(index, job, error)
        self.index, self.job, self.error = index, job, error

    def __str__(self) -> str:
        return f"job {self.index} failed: {self.error}\n  job: {self.job}"


def worker_environment() -> dict:
    """What the results of this process depend on, besides the jobs themselves.

    Returns
    -------
    dict
        ``python``, ``numpy`` and ``scipy`` versions, the processor
        architecture (``machine``) and the values of
        :data:`BLAS_THREAD_VARIABLES` (``None`` where unset).
    """
    import numpy
    import scipy

    env = {
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "machine": platform.machine(),
    }
    env.update({name: os.environ.get(name) for name in BLAS_THREAD_VARIABLES})
    return env


def chunk_size(jobs: int, threads: int) -> int:
    """How many jobs to put in one Dask task.

    At most :data:`MAX_CHUNK`, and small enough that every worker thread gets
    :data:`CHUNKS_PER_THREAD` tasks or more.

    Parameters
    ----------
    jobs : int
        Number of jobs (>= 0).
    threads : int
        Worker threads of the cluster (>= 1).

    Returns
    -------
    int
        The chunk size, >= 1.

    Raises
    ------
    ValueError
        If ``jobs`` is negative or ``threads`` is below 1.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 0:
        raise ValueError(f"jobs must be a non-negative integer, got {jobs!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    return max(1, min(MAX_CHUNK, jobs // (CHUNKS_PER_THREAD * threads)))


def _describe(job: Any, limit: int = 300) -> str:
    text = repr(job)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _call(fn: Callable, index: int, job: Any) -> Any:
    try:
        return fn(job)
    except Exception as exc:
        raise JobError(index, _describe(job), f"{type(exc).__name__}: {exc}") from exc


class _Chunk:
    """Consecutive jobs sent as one Dask task (an opaque object, so that Dask does not walk
    into the jobs' tuples, lists and dataclasses)."""

    __slots__ = ("fn", "jobs", "start")

    def __init__(self, fn: Callable, start: int, jobs: list):
        self.fn, self.start, self.jobs = fn, start, jobs


def _run_chunk(chunk: _Chunk) -> tuple[tuple[str, int], dict, list]:
    out = [_call(chunk.fn, i, job) for i, job in enumerate(chunk.jobs, chunk.start)]
    return (socket.gethostname(), os.getpid()), worker_environment(), out


class _Progress:
    """Jobs done out of a total, elapsed time and time left, on a stream: one line redrawn
    on a terminal, else a line at every tenth of the batch."""

    def __init__(self, total: int, label: str, enabled: bool, stream: TextIO | None = None):
        self.total, self.label, self.enabled = total, label, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done, self.t0, self.shown, self.last = 0, time.perf_counter(), -1, 0.0

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if self.done == self.total or now - self.last >= 0.2:
                self.last = now
                self.stream.write("\r" + self.line(now))
                if self.done == self.total:
                    self.stream.write("\n")
                self.stream.flush()
        else:
            tenth = 10 * self.done // max(self.total, 1)
            if tenth > self.shown:
                self.shown = tenth
                print(self.line(now), file=self.stream, flush=True)

    def line(self, now: float) -> str:
        elapsed = now - self.t0
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(20 * frac)
        left = f", ~{_clock(elapsed * (1 - frac) / frac)} left" if 0 < frac < 1 else ""
        return (
            f"{self.label}: [{bar:20}] {self.done}/{self.total} ({frac:.0%}) "
            f"{_clock(elapsed)} elapsed{left}"
        )


def _clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _label_key(label: str) -> str:
    """A Dask key prefix from a label: its letters and digits, dashes for the rest."""
    key = "".join(ch if ch.isalnum() else "-" for ch in str(label)).strip("-")
    return key or "jobs"


class Runner:
    """Apply a function to many jobs, here or on a Dask cluster; results in job order.

    Use it as a context manager: entering starts the cluster (or connects to
    it), leaving closes what the runner started. Several :meth:`map` calls
    share one cluster.

    Parameters
    ----------
    workers : int, optional
        Worker processes of a local cluster; default: the machine's CPUs.
        ``1`` (and no ``scheduler``): a plain loop in this process, without Dask.
    scheduler : str, optional
        Address of the scheduler of an existing Dask cluster (e.g.
        ``"tcp://10.0.0.5:8786"``); its workers must have ``asap`` and its
        dependencies installed. Not closed by the runner.
    progress : bool, optional
        Show progress on stderr.
    chunksize : int, optional
        Jobs per Dask task; default :func:`chunk_size`.

    Raises
    ------
    ValueError
        If ``workers`` is not a positive integer, ``workers`` and ``scheduler``
        are both given, ``scheduler`` is not a non-empty string or
        ``chunksize`` is not a positive integer.
    ImportError
        On entering, if Dask is needed and not installed.
    TimeoutError
        On entering, if an existing cluster has no worker within
        :data:`WORKER_TIMEOUT` seconds.

    Examples
    --------
    >>> with Runner(workers=1, progress=False) as r:
    ...     r.map(abs, [-2, 3, -1])
    [2, 3, 1]
    """

    def __init__(
        self,
        workers: int | None = None,
        scheduler: str | None = None,
        progress: bool = True,
        chunksize: int | None = None,
    ):
        if workers is not None and (
            isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
        ):
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        if scheduler is not None:
            if not isinstance(scheduler, str) or not scheduler.strip():
                raise ValueError(f"scheduler must be an address string, got {scheduler!r}")
            if workers is not None:
                raise ValueError(
                    "workers and scheduler were both given: the workers of an existing "
                    "cluster are started with it, so give one or the other"
                )
        if chunksize is not None and (
            isinstance(chunksize, bool) or not isinstance(chunksize, int) or chunksize < 1
        ):
            raise ValueError(f"chunksize must be a positive integer, got {chunksize!r}")
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        self.scheduler = scheduler
        self.progress = bool(progress)
        self.chunksize = chunksize
        self._client = None
        self._cluster = None
        self._envs: dict[tuple, dict] = {}  # environment -> {"environment", "processes"}

    @property
    def distributed(self) -> bool:
        """Whether the jobs go to Dask (``False``: a loop in this process)."""
        return self.scheduler is not None or self.workers > 1

    @property
    def environments(self) -> list[dict]:
        """Each distinct :func:`worker_environment` that ran jobs so far, with the number of
        processes that had it (key ``processes``)."""
        return [{**e["environment"], "processes": len(e["processes"])} for e in self._envs.values()]

    def __enter__(self) -> Runner:
        if self.distributed and self._client is None:
            self._open()
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _open(self) -> None:
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ImportError(
                "running on several workers needs Dask: pip install 'asap[distributed]' "
                "(or use workers=1)"
            ) from exc
        if self.scheduler is not None:
            self._client = Client(self.scheduler)
            try:
                self._client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            except BaseException:
                self.close()
                raise
            return
        # one BLAS thread per worker, set before the worker process starts and imports NumPy;
        # and, for batches the scheduler queues (more tasks than twice the threads), one task
        # at a time on each worker thread, so that a worker that dies takes down only the
        # chunk it was running rather than the next one too
        environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
        environ.update({name: "1" for name in BLAS_THREAD_VARIABLES})
        config = {
            "distributed.nanny.pre-spawn-environ": environ,
            "distributed.scheduler.worker-saturation": 1.0,
        }
        with dask.config.set(config):
            self._cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
        try:
            self._client = Client(self._cluster)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Close the client, and the local cluster if the runner started it."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()

    def map(self, fn: Callable[[Any], Any], jobs: Sequence, label: str = "runs") -> list:
        """``[fn(job) for job in jobs]``, computed here or on the cluster.

        Parameters
        ----------
        fn : callable
            A function of one job; on a cluster it must be importable by the
            workers (a module-level function) or picklable by value.
        jobs : sequence
            The jobs: independent of each other, each one deterministic.
        label : str, optional
            Name of the batch in the progress display.

        Returns
        -------
        list
            The results, in the order of ``jobs``.

        Raises
        ------
        ValueError
            If ``fn`` is not callable or ``jobs`` is not a sequence.
        JobError
            If a job raises, or its worker dies; the remaining jobs are cancelled.
        RuntimeError
            If the runner is for Dask and was not entered (``with Runner(...) as r``).
        """
        if not callable(fn):
            raise ValueError(f"fn must be callable, got {type(fn).__name__}")
        if isinstance(jobs, (str, bytes)) or not isinstance(jobs, Sequence):
            raise ValueError(
                f"jobs must be a sequence (a list or tuple), got {type(jobs).__name__}"
            )
        jobs = list(jobs)
        progress = _Progress(len(jobs), label, self.progress)
        if not self.distributed:
            out = []
            for i, job in enumerate(jobs):
                out.append(_call(fn, i, job))
                progress.update(1)
            self._record((socket.gethostname(), os.getpid()), worker_environment())
            return out
        if self._client is None:
            raise RuntimeError("a Runner for Dask must be entered first: with Runner(...) as r")
        return self._map_dask(fn, jobs, progress)

    def _record(self, process: tuple, env: dict) -> None:
        entry = self._envs.setdefault(
            tuple(sorted(env.items(), key=lambda kv: kv[0])),
            {"environment": env, "processes": set()},
        )
        entry["processes"].add(process)

    @staticmethod
    def _fail(fut, chunk: _Chunk) -> None:
        """Raise the :class:`JobError` of a failed chunk: the one its job raised, or one for a
        worker that died (or a task that could not run there)."""
        try:
            fut.result()
        except JobError:
            raise
        except Exception as exc:
            first, last = chunk.start, chunk.start + len(chunk.jobs) - 1
            what = f"job {first}" if first == last else f"jobs {first}-{last}"
            raise JobError(
                first,
                _describe(chunk.jobs[0]),
                f"{type(exc).__name__}: the worker holding {what} died, or could not run it: {exc}",
            ) from exc
        raise JobError(chunk.start, _describe(chunk.jobs[0]), f"its task ended as {fut.status!r}")

    def _map_dask(self, fn: Callable, jobs: list, progress: _Progress) -> list:
        from distributed import as_completed

        if not jobs:
            return []
        threads = max(1, sum(self._client.nthreads().values()))
        size = self.chunksize or chunk_size(len(jobs), threads)
        chunks = [_Chunk(fn, s, jobs[s : s + size]) for s in range(0, len(jobs), size)]
        token = uuid.uuid4().hex[:12]
        keys = [f"{_label_key(progress.label)}-{token}-{c.start}" for c in chunks]
        futures = self._client.map(_run_chunk, chunks, key=keys, pure=False)
        by_key = {f.key: c for f, c in zip(futures, chunks)}
        parts: dict[int, list] = {}
        try:
            # every future that has finished since the last look, its results in one gather
            for batch in as_completed(futures).batches():
                failed = [f for f in batch if f.status != "finished"]
                if failed:  # the first job that failed, of those seen together
                    fut = min(failed, key=lambda f: by_key[f.key].start)
                    self._fail(fut, by_key[fut.key])
                for fut, (process, env, out) in zip(batch, self._client.gather(batch)):
                    self._record(process, env)
                    parts[by_key[fut.key].start] = out
                    progress.update(len(out))
                    fut.release()
        except BaseException:
            self._client.cancel(futures)
            raise
        return [r for start in sorted(parts) for r in parts[start]]


def map_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    label: str = "runs",
    chunksize: int | None = None,
) -> list:
    """``[fn(job) for job in jobs]`` in this process or on a Dask cluster, in job order.

    One batch on a :class:`Runner` opened and closed by the call (a local
    cluster is started and closed; an existing one is left running).

    Parameters
    ----------
    fn : callable
        A function of one job (module-level, so that workers can import it).
    jobs : sequence
        Independent, deterministic jobs.
    workers : int, optional
        Local worker processes (default: the machine's CPUs); ``1`` and no
        ``scheduler``: a loop in this process, without Dask.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    progress : bool, optional
        Show progress on stderr.
    label : str, optional
        Name of the batch in the progress display.
    chunksize : int, optional
        Jobs per Dask task (default :func:`chunk_size`).

    Returns
    -------
    list
        The results, in the order of ``jobs``.

    Raises
    ------
    ValueError
        On a bad argument (see :class:`Runner` and :meth:`Runner.map`).
    JobError
        If a job raises or its worker dies.

    Examples
    --------
    >>> map_jobs(abs, [-2, 3, -1], workers=1, progress=False)
    [2, 3, 1]
    """
    with Runner(workers, scheduler, progress, chunksize) as runner:
        return runner.map(fn, jobs, label=label)
