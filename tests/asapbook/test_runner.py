"""The benchmark's runner (:mod:`asapbook.runner`): jobs in this process or on a Dask
cluster, results in job order, the same results either way, failures named."""

from __future__ import annotations

import dataclasses
import io
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from asapbook import benchmark as B
from asapbook import runner as R

SHORT = dataclasses.replace(B.SETTINGS, loop=B.SETTINGS.loop.replace(steps=30))


def run_job(job):
    """A benchmark run as a dict, from (task, controller, condition, params)."""
    task, controller, condition, params = job
    return dataclasses.asdict(B.run_one(task, controller, condition, SHORT, params))


def inverse(x):
    return 1.0 / x


def slow_square(job):
    i, delay = job
    time.sleep(delay)
    return i * i


def exit_on_one(x):
    if x == 1:
        os._exit(3)  # the worker process dies, as on a segfault or an out-of-memory kill
    return x


def worker_children() -> set[int]:
    """Child processes of this one, but the resource tracker multiprocessing keeps for good."""
    import psutil

    return {
        p.pid
        for p in psutil.Process().children(recursive=True)
        if not any("resource_tracker" in part for part in p.cmdline())
    }


@pytest.fixture(scope="module")
def small_suite():
    tasks = B.generate_tasks(2, "arap", seed=0, settings=SHORT)
    tasks += B.generate_tasks(2, "elastic", seed=0, settings=SHORT)
    return [
        (t, c, cond, params)
        for t in tasks
        for c, params in (("asap", {}), ("dr", {"k": 5.0}))
        for cond in ("clean", "noise")
    ]


@pytest.fixture(scope="module")
def serial_results(small_suite):
    return R.map_jobs(run_job, small_suite, workers=1, progress=False)


@pytest.fixture(scope="module")
def by_value():
    """Dask installed, and this module's functions sent to workers by value (they could not
    import the test module)."""
    pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def cluster(by_value):
    """A 2-worker local cluster on which a job that kills its worker fails at once, and only
    that job (a worker holds no task but the one it runs, as on the runner's own cluster)."""
    import dask
    from distributed import LocalCluster

    before = worker_children()
    config = {
        "distributed.scheduler.allowed-failures": 0,
        "distributed.scheduler.worker-saturation": 1.0,
    }
    with dask.config.set(config):
        cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield cl
    cl.close()
    assert worker_children() <= before, "the cluster's worker processes outlived it"


# -- in this process ------------------------------------------------------------------------


def test_one_worker_is_a_loop_in_this_process_without_dask():
    code = (
        "import sys, asap, asapbook.benchmark\n"
        "from asapbook.runner import map_jobs\n"
        "print('dask' in sys.modules or 'distributed' in sys.modules)\n"
        "out = map_jobs(abs, [-2, 3, -1, -7], workers=1, progress=False)\n"
        "print(out, 'dask' in sys.modules or 'distributed' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["False", "[2, 3, 1, 7] False"]


def test_a_failing_job_names_its_index_in_process():
    with pytest.raises(R.JobError) as info:
        R.map_jobs(inverse, [1.0, 2.0, 0.0, 4.0], workers=1, progress=False)
    err = info.value
    assert err.index == 2 and err.job == "0.0"
    assert err.error.startswith("ZeroDivisionError")
    assert isinstance(err.__cause__, ZeroDivisionError)
    assert "job 2 failed" in str(err)


CALLS: list = []


def logged_negation(x):
    CALLS.append(x)
    return -x


def test_a_cost_sends_the_costliest_jobs_first_and_results_stay_in_job_order():
    CALLS.clear()
    jobs = [3, 1, 4, 1, 5, 9, 2, 6]
    with R.Runner(workers=1, progress=False) as r:
        assert r.map(logged_negation, jobs, cost=lambda x: x) == [-x for x in jobs]
    assert CALLS == [9, 6, 5, 4, 3, 2, 1, 1]  # costliest first, ties in job order
    CALLS.clear()
    assert R.Runner(workers=1, progress=False).map(logged_negation, jobs) == [-x for x in jobs]
    assert CALLS == jobs  # without a cost: in job order


def test_a_failing_job_under_a_cost_names_its_own_index():
    with pytest.raises(R.JobError) as info:
        R.Runner(workers=1, progress=False).map(inverse, [1.0, 0.0, 4.0], cost=lambda x: -x)
    assert info.value.index == 1 and info.value.job == "0.0"


@pytest.mark.parametrize("cost", [lambda x: "big", lambda x: float("nan"), lambda x: True, 3])
def test_a_cost_that_is_not_a_number_is_named(cost):
    with pytest.raises(ValueError, match="cost"):
        R.Runner(workers=1, progress=False).map(abs, [1, 2], cost=cost)


def test_busy_time_adds_up_the_jobs_and_a_submitted_job_runs_when_asked_in_process():
    CALLS.clear()
    with R.Runner(workers=1, progress=False) as r:
        pending = r.submit(logged_negation, 7)
        assert CALLS == [] and r.busy_time == 0.0  # without Dask it runs when asked for
        r.map(slow_square, [(1, 0.05), (2, 0.05)])
        assert 0.1 <= r.busy_time < 1.0
        assert pending.result() == -7 and pending.result() == -7 and CALLS == [7]
    with pytest.raises(R.JobError, match="ZeroDivisionError"):
        R.Runner(workers=1, progress=False).submit(inverse, 0.0).result()
    with pytest.raises(ValueError, match="callable"):
        R.Runner(workers=1, progress=False).submit(42, 0)


def test_progress_is_a_line_per_tenth_on_stderr(capsys):
    assert R.map_jobs(abs, list(range(-20, 0)), workers=1, label="rods") == list(range(20, 0, -1))
    err = capsys.readouterr().err.strip().split("\n")
    # 1/20 starts the first tenth, then one line per tenth up to 20/20
    assert len(err) == 11
    assert err[0].startswith("rods: [") and " 1/20 (5%) " in err[0]
    assert err[-1].startswith("rods: [####################] 20/20 (100%) ")
    assert all("elapsed" in line for line in err)
    R.map_jobs(abs, [-1, -2], workers=1, progress=False)
    assert capsys.readouterr().err == ""


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_a_terminal_is_one_line_redrawn(monkeypatch):
    monkeypatch.setattr(sys, "stderr", Terminal())
    assert R.map_jobs(abs, [-1, -2, -3], workers=1, label="rods") == [1, 2, 3]
    out = sys.stderr.getvalue()
    assert out.startswith("\rrods: [") and out.endswith("\n") and out.count("\n") == 1
    assert out.rsplit("\r", 1)[1].startswith("rods: [####################] 3/3 (100%) ")


def test_chunks_are_small_and_every_thread_gets_several():
    assert R.chunk_size(0, 2) == 1
    assert R.chunk_size(7, 2) == 1  # fewer jobs than 4 per thread: one job a task
    assert R.chunk_size(20, 2) == 2  # 20 // (4 * 2)
    assert R.chunk_size(100, 4) == 6  # 100 // 16
    assert R.chunk_size(4200, 2) == R.MAX_CHUNK == 8
    for bad in (dict(jobs=-1, threads=2), dict(jobs=3, threads=0), dict(jobs=2.0, threads=1)):
        with pytest.raises(ValueError, match="jobs|threads"):
            R.chunk_size(**bad)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        (dict(workers=0), "workers"),
        (dict(workers=2.5), "workers"),
        (dict(workers=True), "workers"),
        (dict(scheduler=""), "scheduler"),
        (dict(scheduler=8786), "scheduler"),
        (dict(workers=2, scheduler="tcp://127.0.0.1:8786"), "workers and scheduler"),
        (dict(chunksize=0), "chunksize"),
    ],
)
def test_bad_runner_arguments_are_named(kwargs, word):
    with pytest.raises(ValueError, match=word):
        R.Runner(**kwargs)


def test_bad_map_arguments_are_named():
    with R.Runner(workers=1, progress=False) as r:
        with pytest.raises(ValueError, match="fn must be callable"):
            r.map(3, [1])
        with pytest.raises(ValueError, match="jobs must be a sequence"):
            r.map(abs, iter([1, 2]))
        with pytest.raises(ValueError, match="jobs must be a sequence"):
            r.map(abs, "abc")
        assert r.map(abs, ()) == []


def test_a_dask_runner_must_be_entered_before_it_maps():
    runner = R.Runner(workers=2, progress=False)  # not entered: nothing started
    assert runner.distributed
    with pytest.raises(RuntimeError, match="entered"):
        runner.map(abs, [1])


def test_the_environment_of_this_process_is_recorded(serial_results):
    with R.Runner(workers=1, progress=False) as r:
        r.map(abs, [1, -1])
        r.map(abs, [2])
    (env,) = r.environments
    assert env["numpy"] == np.__version__ and env["processes"] == 1
    assert set(R.BLAS_THREAD_VARIABLES) <= set(env)


# -- on Dask ----------------------------------------------------------------------------------


def test_a_small_suite_gives_the_same_results_on_two_workers(by_value, small_suite, serial_results):
    before = worker_children()
    parallel = R.map_jobs(run_job, small_suite, workers=2, progress=False)
    # the local cluster was started and closed by the call: no worker process is left
    assert worker_children() <= before
    assert len(parallel) == len(serial_results) == 16
    # the runs are not all alike, so equality below says something
    assert len({r["final_error"] for r in serial_results}) >= 12
    for job, a, b in zip(small_suite, serial_results, parallel):
        assert (a["task"], a["plant"], a["controller"], a["condition"]) == (
            job[0].id,
            job[0].plant,
            job[1],
            job[2],
        )
        for key in B.DETERMINISTIC_FIELDS:
            assert a[key] == b[key], (key, a, b)  # exactly equal, floats too
        assert {k: v for k, v in a.items() if k not in B.TIMING_FIELDS} == {
            k: v for k, v in b.items() if k not in B.TIMING_FIELDS
        }


def test_results_come_back_in_job_order_from_an_existing_cluster(cluster):
    # the first jobs sleep longest, so the later ones finish first
    jobs = [(i, 0.05 * (6 - i)) for i in range(6)]
    with R.Runner(scheduler=cluster.scheduler_address, progress=False, chunksize=1) as r:
        assert r.map(slow_square, jobs) == [0, 1, 4, 9, 16, 25]
        assert r.map(abs, list(range(-40, 0))) == list(range(40, 0, -1))  # chunks of 5
        (env,) = r.environments
    assert env["numpy"] == np.__version__ and 1 <= env["processes"] <= 2
    assert env["OPENBLAS_NUM_THREADS"] == env["OMP_NUM_THREADS"] == "1"
    # the runner did not close a cluster it did not start
    assert cluster.status.name == "running" and len(cluster.scheduler_info["workers"]) == 2


def test_a_cost_on_the_cluster_reorders_the_work_not_the_results(cluster):
    jobs = [(i, 0.02 * (i % 3)) for i in range(12)]
    with R.Runner(scheduler=cluster.scheduler_address, progress=False, chunksize=2) as r:
        slow = r.submit(slow_square, (5, 0.3))  # runs beside the batch below
        assert r.map(slow_square, jobs, cost=lambda j: j[1]) == [i * i for i in range(12)]
        assert slow.result() == 25
        # the jobs slept 0.24 s and the submitted one 0.3 s, wherever they ran
        assert 0.54 <= r.busy_time < 5.0
        with pytest.raises(R.JobError) as info:
            r.map(inverse, [1.0, 2.0, 0.0, 4.0, 5.0], cost=lambda x: x)
        assert info.value.index == 2 and info.value.job == "0.0"
        with pytest.raises(R.JobError, match="ZeroDivisionError"):
            r.submit(inverse, 0.0).result()


@pytest.mark.parametrize("chunksize", [1, 3])
def test_a_failing_job_on_the_cluster_names_its_index(cluster, chunksize):
    with pytest.raises(R.JobError) as info:
        R.map_jobs(
            inverse,
            [1.0, 2.0, 0.0, 4.0, 5.0],
            scheduler=cluster.scheduler_address,
            progress=False,
            chunksize=chunksize,
        )
    assert info.value.index == 2 and info.value.job == "0.0"
    assert info.value.error.startswith("ZeroDivisionError")


def test_run_suite_on_the_cluster_matches_run_suite_in_process(cluster):
    small = dict(settings=SHORT, log=None, plants=("arap",), controllers=("asap", "dr"))
    *_, serial = B.run_suite(1, 1, workers=1, **small)
    *_, remote = B.run_suite(1, 1, scheduler=cluster.scheduler_address, **small)
    # 1 test task, with both controllers under every condition, after tuning on 1 tuning task
    runs = 1 * 2 * len(B.CONDITIONS)
    assert len(serial["results"]) == len(remote["results"]) == runs
    assert serial["chosen"] == remote["chosen"] and serial["sweeps"] == remote["sweeps"]
    for a, b in zip(serial["results"], remote["results"]):
        assert {k: v for k, v in a.items() if k not in B.TIMING_FIELDS} == {
            k: v for k, v in b.items() if k not in B.TIMING_FIELDS
        }
    assert serial["machine"]["workers"][0]["processes"] == 1
    assert sum(e["processes"] for e in remote["machine"]["workers"]) in (1, 2)


def test_a_worker_that_dies_fails_its_job_instead_of_hanging(cluster):
    # last in the file: the cluster's nanny restarts the worker afterwards
    address = cluster.scheduler_address
    with pytest.raises(R.JobError) as info:
        R.map_jobs(exit_on_one, [1], scheduler=address, progress=False)
    assert info.value.index == 0 and info.value.job == "1"
    assert info.value.error.startswith("KilledWorker: the worker holding job 0 died")
    # in a chunk, the worker's death is put on the chunk: which of its jobs did it is unknown
    with pytest.raises(R.JobError) as info:
        R.map_jobs(exit_on_one, [0, 1, 2], scheduler=address, progress=False, chunksize=3)
    assert info.value.index == 0 and "the worker holding jobs 0-2 died" in info.value.error
