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
(jobs done, elapsed time, time left) goes to stderr. Given a ``cost`` estimate per
job, :meth:`Runner.map` sends the costliest first, so that the batch does not
wait at its end for one slow chunk while the other workers idle; and
:meth:`Runner.submit` starts one job that runs beside the batches that follow
(the results are the same in any order). :attr:`Runner.busy_time` adds up the
seconds the jobs computed: about the wall time of the same work on one worker.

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
from urllib.parse import urlsplit

from asap._checks import as_count, as_flag

__all__ = [
    "BLAS_THREAD_VARIABLES",
    "CHUNKS_PER_THREAD",
    "CONNECT_TIMEOUT",
    "MAX_CHUNK",
    "WORKER_TIMEOUT",
    "JobError",
    "Pending",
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
#: Seconds to wait for a scheduler's address to answer at all before giving up.
CONNECT_TIMEOUT = 5.0

#: The address schemes of a Dask scheduler this runner can check before connecting.
_SCHEMES = ("tcp", "tls")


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
    jobs = as_count(jobs, "jobs (the number of jobs)")
    threads = as_count(threads, "threads (worker threads of the cluster)", minimum=1)
    return max(1, min(MAX_CHUNK, jobs // (CHUNKS_PER_THREAD * threads)))


def _scheduler_host(address: str) -> tuple[str, int] | None:
    """The host and port of a scheduler's address (``tcp://host:port``, ``tls://...`` or
    ``host:port``), None for another scheme (left to Dask); refused if malformed."""
    text = address.strip()
    if "://" not in text:
        text = "tcp://" + text
    parts = urlsplit(text)
    if parts.scheme not in _SCHEMES:
        return None
    try:
        port = parts.port
    except ValueError as exc:
        raise ValueError(f"scheduler address {address!r} has a port that is not a number") from exc
    if not parts.hostname or port is None:
        raise ValueError(
            f"scheduler address {address!r} must name a host and a port, e.g. "
            "'tcp://10.0.0.5:8786' (Dask's scheduler listens on 8786 by default)"
        )
    return parts.hostname, port


def _check_reachable(address: str, timeout: float | None = None) -> None:
    """Refuse, within ``CONNECT_TIMEOUT`` seconds, a scheduler address nothing answers at
    (otherwise Dask waits its own, longer, timeout before it says so)."""
    where = _scheduler_host(address)
    if where is None:
        return
    try:
        with socket.create_connection(where, timeout=timeout or CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise ValueError(
            f"no Dask scheduler answers at {address!r} ({exc.strerror or exc}): start one "
            "(dask scheduler) and give the address it prints, or run with workers=N on "
            "this machine"
        ) from exc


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

    __slots__ = ("fn", "indices", "jobs", "start")

    def __init__(self, fn: Callable, start: int, jobs: list, indices: list[int] | None = None):
        self.fn, self.start, self.jobs = fn, start, jobs
        # the jobs' indices in the batch (consecutive from ``start`` unless a cost reordered them)
        self.indices = list(range(start, start + len(jobs))) if indices is None else indices


def _run_chunk(chunk: _Chunk) -> tuple[tuple[str, int], dict, list, float]:
    t0 = time.perf_counter()
    out = [_call(chunk.fn, i, job) for i, job in zip(chunk.indices, chunk.jobs)]
    elapsed = time.perf_counter() - t0
    return (socket.gethostname(), os.getpid()), worker_environment(), out, elapsed


def _order(jobs: list, cost: Callable[[Any], float] | None) -> list[int]:
    """Job indices, costliest first (ties and ``cost=None``: in job order)."""
    if cost is None:
        return list(range(len(jobs)))
    costs = []
    for i, job in enumerate(jobs):
        c = cost(job)
        if isinstance(c, bool) or not isinstance(c, (int, float)) or c != c:
            raise ValueError(f"cost(job {i}) must be a number, got {c!r}")
        costs.append(float(c))
    return sorted(range(len(jobs)), key=lambda i: -costs[i])


class Pending:
    """A job started by :meth:`Runner.submit`; :meth:`result` waits for it.

    Without Dask the job runs when :meth:`result` is first called.
    """

    def __init__(self, runner: Runner, chunk: _Chunk, future: Any = None):
        self._runner, self._chunk, self._future = runner, chunk, future
        self._done, self._value = False, None

    def result(self) -> Any:
        """The job's result (computed once).

        Raises
        ------
        JobError
            If the job raised, or its worker died.
        """
        if not self._done:
            if self._future is None:
                process, env, out, elapsed = _run_chunk(self._chunk)
            else:
                fut, self._future = self._future, None
                try:
                    process, env, out, elapsed = fut.result()
                except Exception:
                    Runner._fail(fut, self._chunk)
            self._runner._record(process, env)
            self._runner.busy_time += elapsed
            self._value, self._done = out[0], True
        return self._value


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
        If ``workers`` is not a positive integer (a NumPy integer is one),
        ``workers`` and ``scheduler`` are both given, ``scheduler`` is not an
        address with a host and a port (``tcp://`` or ``tls://``; another scheme
        is left to Dask), ``chunksize`` is not a positive integer or
        ``progress`` not a bool; and on entering, if nothing answers at the
        scheduler's address within :data:`CONNECT_TIMEOUT` seconds.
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
        if workers is not None:
            try:
                workers = as_count(workers, "workers", minimum=1)
            except ValueError as exc:
                raise ValueError(f"workers must be a positive integer, got {workers!r}") from exc
        if scheduler is not None:
            if not isinstance(scheduler, str) or not scheduler.strip():
                raise ValueError(f"scheduler must be an address string, got {scheduler!r}")
            if workers is not None:
                raise ValueError(
                    "workers and scheduler were both given: the workers of an existing "
                    "cluster are started with it, so give one or the other"
                )
            _scheduler_host(scheduler)  # the address's form, before anything is started
        if chunksize is not None:
            try:
                chunksize = as_count(chunksize, "chunksize", minimum=1)
            except ValueError as exc:
                raise ValueError(
                    f"chunksize must be a positive integer, got {chunksize!r}"
                ) from exc
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        self.scheduler = scheduler
        self.progress = as_flag(progress, "progress")
        self.chunksize = chunksize
        self._client = None
        self._cluster = None
        self._envs: dict[tuple, dict] = {}  # environment -> {"environment", "processes"}
        #: seconds the jobs computed, summed over the jobs (every batch and submitted job so far)
        self.busy_time = 0.0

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
            _check_reachable(self.scheduler)
            self._client = Client(self.scheduler, timeout=f"{WORKER_TIMEOUT}s")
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

    def submit(self, fn: Callable[[Any], Any], job: Any) -> Pending:
        """Start ``fn(job)`` on the cluster now, beside the batches that follow; or, without
        Dask, when its :meth:`Pending.result` is asked for.

        Parameters
        ----------
        fn : callable
            A function of one job (importable by the workers, or picklable by value).
        job : object
            Its argument.

        Returns
        -------
        Pending
            The job; ``result()`` waits for it.

        Raises
        ------
        ValueError
            If ``fn`` is not callable.
        RuntimeError
            If the runner is for Dask and was not entered.
        """
        if not callable(fn):
            raise ValueError(f"fn must be callable, got {type(fn).__name__}")
        chunk = _Chunk(fn, 0, [job])
        if not self.distributed:
            return Pending(self, chunk)
        if self._client is None:
            raise RuntimeError("a Runner for Dask must be entered first: with Runner(...) as r")
        key = f"{_label_key(getattr(fn, '__name__', 'job'))}-{uuid.uuid4().hex[:12]}"
        return Pending(self, chunk, self._client.submit(_run_chunk, chunk, key=key))

    def map(
        self,
        fn: Callable[[Any], Any],
        jobs: Sequence,
        label: str = "runs",
        cost: Callable[[Any], float] | None = None,
    ) -> list:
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
        cost : callable, optional
            ``cost(job)``, an estimate of how long a job takes (any unit): the jobs
            are sent costliest first. It changes when each job runs, not its result.

        Returns
        -------
        list
            The results, in the order of ``jobs``.

        Raises
        ------
        ValueError
            If ``fn`` is not callable, ``jobs`` is not a sequence or ``cost`` does not give a
            number.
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
        if cost is not None and not callable(cost):
            raise ValueError(f"cost must be callable or None, got {type(cost).__name__}")
        jobs = list(jobs)
        order = _order(jobs, cost)
        progress = _Progress(len(jobs), label, self.progress)
        if not self.distributed:
            out: list = [None] * len(jobs)
            for i in order:
                t0 = time.perf_counter()
                out[i] = _call(fn, i, jobs[i])
                self.busy_time += time.perf_counter() - t0
                progress.update(1)
            self._record((socket.gethostname(), os.getpid()), worker_environment())
            return out
        if self._client is None:
            raise RuntimeError("a Runner for Dask must be entered first: with Runner(...) as r")
        return self._map_dask(fn, jobs, order, progress)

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
            idx = chunk.indices
            if len(idx) == 1:
                what = f"job {idx[0]}"
            elif idx == list(range(idx[0], idx[0] + len(idx))):
                what = f"jobs {idx[0]}-{idx[-1]}"
            else:
                what = "jobs " + ", ".join(map(str, idx))
            raise JobError(
                idx[0],
                _describe(chunk.jobs[0]),
                f"{type(exc).__name__}: the worker holding {what} died, or could not run it: {exc}",
            ) from exc
        raise JobError(
            chunk.indices[0], _describe(chunk.jobs[0]), f"its task ended as {fut.status!r}"
        )

    def _map_dask(self, fn: Callable, jobs: list, order: list[int], progress: _Progress) -> list:
        from distributed import as_completed

        if not jobs:
            return []
        threads = max(1, sum(self._client.nthreads().values()))
        size = self.chunksize or chunk_size(len(jobs), threads)
        # chunks of jobs in the order they are sent: in job order unless a cost reordered them
        # (then ``start`` is a position in ``order``, mapped back below)
        sent = [jobs[i] for i in order]
        chunks = [
            _Chunk(fn, s, sent[s : s + size], order[s : s + size])
            for s in range(0, len(sent), size)
        ]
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
                    fut = min(failed, key=lambda f: min(by_key[f.key].indices))
                    self._fail(fut, by_key[fut.key])
                for fut, (process, env, out, elapsed) in zip(batch, self._client.gather(batch)):
                    self._record(process, env)
                    self.busy_time += elapsed
                    parts[by_key[fut.key].start] = out
                    progress.update(len(out))
                    fut.release()
        except BaseException:
            self._client.cancel(futures)
            raise
        results: list = [None] * len(jobs)
        for start, out in parts.items():
            for k, r in enumerate(out, start):
                results[order[k]] = r
        return results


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
