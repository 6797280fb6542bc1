"""The campaigns' job runner (famnn.sim.studies.jobs): order, identity across runners, failures, progress."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import dask
import pytest
from click.testing import CliRunner
from distributed import Client

from famnn.sim.cli import main
from famnn.sim.studies import jobs
from famnn.sim.studies.evaluate import bench_worlds, scenario_study
from famnn.sim.studies.jobs import Campaign, Cluster, JobFailed, run_jobs

ROOT = Path(__file__).resolve().parents[3]  # the checkout, where the package ``tests`` lives


def square_or_fail(job):
    """A job: ``job ** 2``, or a ValueError for a negative job."""
    if job < 0:
        raise ValueError(f"negative job {job}")
    return job * job


def offset(shared, job):
    return shared + job


def die_once(marker, job):
    """Kill the worker process the first time job 1 runs (the marker file is made just before)."""
    if job == 1 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return job * 10


def die_always(job):
    os._exit(1)


@pytest.fixture(scope="module")
def local():
    """A LocalCluster of two worker processes, shared by this module's tests."""
    with Campaign(Cluster(workers=2)) as c:
        yield c


# -- the cluster's parameters ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, error, message",
    [
        ({"workers": 0}, ValueError, "Cluster workers must be at least 1, not 0"),
        ({"workers": 1.5}, TypeError, "Cluster workers must be an integer, not 1.5"),
        ({"workers": True}, TypeError, "Cluster workers must be an integer, not True"),
        ({"retries": -1}, ValueError, "Cluster retries must be at least 0, not -1"),
        ({"timeout": 0}, ValueError, "Cluster timeout must be positive, not 0"),
        ({"timeout": "5s"}, TypeError, "Cluster timeout must be a number of seconds, not '5s'"),
        ({"processes": 1}, TypeError, "Cluster processes must be True or False, not 1"),
        (
            {"processes": False, "workers": 2},
            ValueError,
            "Cluster workers must be 1 when the worker runs in this process, not 2",
        ),
        (
            {"scheduler": " "},
            ValueError,
            "Cluster scheduler must be an address such as 'tcp://host:8786', not ' '",
        ),
    ],
)
def test_cluster_refuses_bad_parameters(kw, error, message):
    with pytest.raises(error) as e:
        Cluster(**kw)
    assert str(e.value) == message


def test_cluster_describes_itself():
    assert Cluster().describe() == "a local dask cluster of 2 worker processes"
    assert Cluster(workers=1).describe() == "a local dask cluster of 1 worker process"
    assert Cluster.here().describe() == "one worker in this process"
    assert Cluster(scheduler="tcp://10.0.0.5:8786").describe() == "the dask scheduler at tcp://10.0.0.5:8786"


# -- results --------------------------------------------------------------------------------------


def test_results_come_in_the_order_of_the_jobs(local):
    jobs = list(range(40))[::-1]
    assert local.run(square_or_fail, jobs, desc="squares", progress=False) == [j * j for j in jobs]
    assert local.run(offset, jobs, desc="offsets", shared=100, progress=False) == [100 + j for j in jobs]
    # items cut into jobs of 7: the items' results, in their order
    assert local.run(_squares, jobs, desc="chunks", chunk=7, progress=False) == [j * j for j in jobs]


def _squares(items):
    return [square_or_fail(j) for j in items]


def test_no_jobs_give_no_results():
    assert run_jobs(square_or_fail, [], desc="none", progress=False) == []


def test_a_chunked_job_must_answer_every_item(local):
    with pytest.raises(RuntimeError) as e:
        local.run(_first, [1, 2, 3], desc="short", chunk=2, progress=False)
    assert str(e.value) == "short: a job of 2 items returned 1 results"


def _first(items):
    return items[:1]


@pytest.mark.parametrize("chunk", [0, True, 1.5])
def test_chunk_must_be_a_positive_integer(local, chunk):
    with pytest.raises(ValueError) as e:
        local.run(_squares, [1], desc="c", chunk=chunk, progress=False)
    assert str(e.value) == f"Campaign.run chunk must be a positive integer or None, not {chunk!r}"


def test_a_closed_campaign_refuses_to_run():
    with pytest.raises(RuntimeError) as e:
        Campaign(Cluster.here()).run(square_or_fail, [1], desc="x")
    assert str(e.value) == "Campaign.run needs an open campaign: use 'with Campaign(cluster) as c'"


def test_a_campaign_gives_the_same_report_in_this_process_and_on_a_local_cluster(model):
    here = bench_worlds(model, n=6, cluster=Cluster.here(), progress=False)
    there = bench_worlds(model, n=6, cluster=Cluster(workers=2), progress=False)
    assert here == there
    a = scenario_study(model, scenarios=("static", "vehicles"), seeds=2, cluster=Cluster.here(), progress=False)
    b = scenario_study(model, scenarios=("static", "vehicles"), seeds=2, cluster=Cluster(workers=2), progress=False)
    assert a == b


# -- failures -------------------------------------------------------------------------------------


@pytest.mark.parametrize("cluster", ["here", "local"])
def test_a_job_that_raises_is_named_in_the_error(local, cluster):
    jobs = [3, 1, -2, 4]
    if cluster == "here":
        with pytest.raises(ValueError) as e:
            run_jobs(square_or_fail, jobs, cluster=Cluster.here(retries=0), desc="squares", progress=False)
        runs = "run 1 time"
    else:
        with pytest.raises(ValueError) as e:
            local.run(square_or_fail, jobs, desc="squares", name=lambda j: f"value {j}", progress=False)
        runs = "run 2 times"  # the default: one retry
    assert str(e.value) == "negative job -2"
    name = "job 2 (value -2)" if cluster == "local" else "job 2"
    assert e.value.__notes__ == [f"in squares, {name}, {runs}"]


def test_a_worker_that_dies_loses_no_result(tmp_path):
    """Job 1 kills its worker once; the scheduler runs it again elsewhere and every result arrives."""
    marker = str(tmp_path / "died")
    got = run_jobs(die_once, range(6), cluster=Cluster(workers=2), desc="dying", shared=marker, progress=False)
    assert os.path.exists(marker)  # the worker did die
    assert got == [0, 10, 20, 30, 40, 50]


def test_a_job_that_kills_every_worker_fails_the_campaign_by_name():
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.raises(JobFailed) as e:
            run_jobs(die_always, ["a", "b"], cluster=Cluster(workers=2), desc="deadly", name=str, progress=False)
    assert str(e.value) in (f"deadly: job {i} ({j}) failed: 1 workers died running it" for i, j in enumerate("ab"))


def test_an_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(JobFailed) as e:
        run_jobs(
            square_or_fail, [1], cluster=Cluster(scheduler="tcp://127.0.0.1:9", timeout=2), desc="x", progress=False
        )
    assert str(e.value).startswith("cannot reach the dask scheduler at tcp://127.0.0.1:9: ")


def test_the_progress_bar_counts_the_jobs(capsys):
    run_jobs(square_or_fail, range(5), cluster=Cluster.here(), desc="counted")
    err = capsys.readouterr().err
    assert "counted" in err and "5/5" in err


# -- a real cluster: a dask scheduler and two dask workers, separate processes on 127.0.0.1 ----------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def scheduler():
    """``dask scheduler`` and two ``dask worker`` processes (one thread each), stopped after the module."""
    dask_cli = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{_free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the workers import this module's jobs by name
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    procs = [
        subprocess.Popen(
            [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"],
            **quiet,
        )
    ]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([dask_cli, "worker", address, "--nthreads", "1", "--no-dashboard"], **quiet))
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_a_campaign_on_a_running_scheduler_equals_the_in_process_run(model, scheduler):
    there = bench_worlds(model, n=4, cluster=Cluster(scheduler=scheduler), progress=False)
    assert there == bench_worlds(model, n=4, cluster=Cluster.here(), progress=False)


def test_a_worker_of_a_running_scheduler_that_dies_loses_no_result(scheduler, tmp_path):
    marker = str(tmp_path / "died")
    got = run_jobs(
        die_once, range(6), cluster=Cluster(scheduler=scheduler), desc="dying", shared=marker, progress=False
    )
    assert os.path.exists(marker) and got == [0, 10, 20, 30, 40, 50]


def test_the_command_sends_its_jobs_to_the_scheduler(model_dir, scheduler, tmp_path):
    args = ["bench-worlds", "--model", str(model_dir), "--n", "3"]
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "a"), "--scheduler", scheduler])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "b"), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "a" / "bench_worlds.json").read_bytes() == (tmp_path / "b" / "bench_worlds.json").read_bytes()


def test_the_command_reports_an_unreachable_scheduler(model_dir, tmp_path, monkeypatch):
    """The real Client's failure to connect, waited for 1 s instead of Cluster's 20 (28 s of the test)."""
    monkeypatch.setattr(jobs, "Client", lambda address, timeout, **kw: Client(address, timeout=1, **kw))
    args = ["bench-worlds", "--model", str(model_dir), "--out", str(tmp_path), "--n", "3"]
    r = CliRunner().invoke(main, [*args, "--scheduler", "tcp://127.0.0.1:9"])
    assert r.exit_code == 1 and "Error: cannot reach the dask scheduler at tcp://127.0.0.1:9" in r.output
