"""Where a campaign's jobs run: dask.distributed, on this machine or on a cluster (docs/campaigns.md).

Every campaign (``famnn faults``, ``sweep-hw``, ``fpga-claim``, ``sweep-bits``,
``scenario-study``, ``train-study``, ``bench-worlds``, ``seu-map``, and the world generation of
``famnn bench``) cuts its work into independent jobs and hands them to :func:`run_jobs`, which
owns everything about running them:

* the client: a running scheduler (``Cluster(scheduler="tcp://host:8786")``), or, by default, a
  ``LocalCluster`` of ``workers`` processes with one thread each, started for the campaign and
  stopped after it; ``Cluster.here()`` runs one worker thread in this process;
* the submission: ``fn(job)``, or ``fn(shared, job)`` where ``shared`` is one object that every job
  reads (a model, recorded inputs), sent to the cluster once rather than with every job;
* the progress bar: tqdm over the jobs as they complete;
* the order of the results: the order of the jobs, whatever order they complete in, so a
  campaign's report does not depend on the cluster, the number of workers or their speed (each
  job carries its own seeds);
* failures: a job that raises is run again ``retries`` times; a worker that dies while it runs a
  job (killed, out of memory, its machine lost) has that job run again on another worker by the
  scheduler, and after ``distributed.scheduler.allowed-failures + 1`` such deaths (dask's
  default: 4) the job is reported failed. A finished result is fetched to this process as soon as
  its job completes, so a worker that dies later takes nothing with it; one that dies before its
  result is fetched has the job recomputed. The campaign either returns every job's result or
  raises: :class:`JobFailed` for a job that killed its workers or a cluster that cannot be
  reached, and the job's own exception (with a note naming the job) for a job that raised every
  time. It is never silently short.

What the workers need: the famnn package of the same version (and its dependencies), importable
by the worker's Python, because jobs are module-level functions pickled by name. Paths in jobs
are absolute (a worker's working directory is its own), and a campaign that writes files from
its jobs (``sweep-hw``, ``fpga-claim``) needs its output folder on a file system the workers share.
"""

from __future__ import annotations

import logging
import uuid
from contextlib import ExitStack
from dataclasses import dataclass

from distributed import Client, LocalCluster, as_completed
from distributed.scheduler import KilledWorker
from tqdm import tqdm


class JobFailed(RuntimeError):
    """A campaign's job could not be run: its workers died, or the cluster cannot be reached."""


@dataclass(frozen=True)
class Cluster:
    """Where jobs run.

    Parameters
    ----------
    scheduler : str or None
        The address of a running dask scheduler (``tcp://host:8786``); None: a local cluster.
    workers : positive int
        The local cluster's worker processes (one thread each); unused with ``scheduler``.
    processes : bool
        False: the local cluster is one worker thread in this process (``Cluster.here()``), for
        tests and debugging; ``workers`` must then be 1.
    retries : int >= 0
        How many times a job that raises is run again before the campaign fails.
    timeout : positive number
        Seconds to wait for the scheduler at ``scheduler`` to answer before the campaign fails.
    """

    scheduler: str | None = None
    workers: int = 2
    processes: bool = True
    retries: int = 1
    timeout: float = 20.0

    def __post_init__(self):
        if self.scheduler is not None and (not isinstance(self.scheduler, str) or not self.scheduler.strip()):
            raise ValueError(f"Cluster scheduler must be an address such as 'tcp://host:8786', not {self.scheduler!r}")
        for name, least in (("workers", 1), ("retries", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError(f"Cluster {name} must be an integer, not {v!r}")
            if v < least:
                raise ValueError(f"Cluster {name} must be at least {least}, not {v!r}")
        if isinstance(self.timeout, bool) or not isinstance(self.timeout, (int, float)):
            raise TypeError(f"Cluster timeout must be a number of seconds, not {self.timeout!r}")
        if not self.timeout > 0:
            raise ValueError(f"Cluster timeout must be positive, not {self.timeout!r}")
        if not isinstance(self.processes, bool):
            raise TypeError(f"Cluster processes must be True or False, not {self.processes!r}")
        if not self.processes and self.workers != 1:
            raise ValueError(f"Cluster workers must be 1 when the worker runs in this process, not {self.workers}")

    @classmethod
    def here(cls, *, retries: int = 1) -> Cluster:
        """One worker thread in this process: no process start-up, nothing pickled between processes."""
        return cls(workers=1, processes=False, retries=retries)

    def describe(self) -> str:
        if self.scheduler is not None:
            return f"the dask scheduler at {self.scheduler}"
        if not self.processes:
            return "one worker in this process"
        return f"a local dask cluster of {self.workers} worker process{'es' if self.workers > 1 else ''}"


class Campaign:
    """An open dask client of ``cluster`` for several rounds of jobs: ``with Campaign(cluster) as c: c.run(...)``.

    A local cluster is started on entry and stopped on exit; a running scheduler is connected to
    and left running.
    """

    def __init__(self, cluster: Cluster | None = None):
        self.cluster = cluster if cluster is not None else Cluster()
        self._stack = ExitStack()
        self.client = None

    def __enter__(self) -> Campaign:
        cluster = self.cluster
        with ExitStack() as stack:
            if cluster.scheduler is not None:
                try:
                    c = Client(cluster.scheduler, timeout=cluster.timeout, set_as_default=False)
                except (OSError, TimeoutError) as e:
                    raise JobFailed(f"cannot reach the dask scheduler at {cluster.scheduler}: {e}") from None
            else:
                local = stack.enter_context(
                    LocalCluster(
                        n_workers=cluster.workers,
                        threads_per_worker=1,
                        processes=cluster.processes,
                        dashboard_address=":0",  # any free port: never 8787, which may be taken
                        silence_logs=logging.CRITICAL,
                    )
                )
                c = Client(local, set_as_default=False)
            self.client = stack.enter_context(c)
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *exc):
        self.client = None
        self._stack.close()

    def run(self, fn, jobs, *, desc: str, shared=None, name=None, chunk: int | None = None, progress: bool = True):
        """``fn(job)`` (or ``fn(shared, job)``) for every job; the results in the order of ``jobs``.

        Parameters
        ----------
        fn : a module-level function (workers import it by name)
        jobs : sequence of picklable job descriptions, each with its own seeds
        desc : the progress bar's label, and the prefix of the jobs' dask keys
        shared : optional object passed to every job as ``fn``'s first argument, sent to the cluster
            once (as a task, which the scheduler runs again if the worker holding it dies)
        name : optional ``name(job) -> str`` for messages; default: the job's index alone
        chunk : optional; then ``jobs`` are items, cut into lists of ``chunk`` items, one job each;
            ``fn`` takes such a list and returns one result per item, and the results are the
            items', in their order (for items too small to be a job each)

        Raises
        ------
        JobFailed
            A job killed every worker that ran it (``allowed-failures + 1`` of them).
        Exception
            A job's own exception, after ``retries`` runs again, with a note naming the job.
        """
        if self.client is None:
            raise RuntimeError("Campaign.run needs an open campaign: use 'with Campaign(cluster) as c'")
        jobs = list(jobs)
        if chunk is not None:
            if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
                raise ValueError(f"Campaign.run chunk must be a positive integer or None, not {chunk!r}")
            parts = [jobs[i : i + chunk] for i in range(0, len(jobs), chunk)]
            label = (lambda p: f"{name(p[0])} .. {name(p[-1])}") if name else None
            done = self.run(fn, parts, desc=desc, shared=shared, name=label, progress=progress)
            for p, d in zip(parts, done):
                if len(d) != len(p):
                    raise RuntimeError(f"{desc}: a job of {len(p)} items returned {len(d)} results")
            return [r for d in done for r in d]
        if not jobs:
            return []
        c, retries = self.client, self.cluster.retries
        token = uuid.uuid4().hex[:8]
        prefix = desc.replace(" ", "-")
        args = ()
        if shared is not None:
            args = (c.submit(_value, shared, key=f"{prefix}-shared-{token}", pure=False),)
        futures = [
            c.submit(fn, *args, job, key=f"{prefix}-{i}-{token}", retries=retries, pure=False)
            for i, job in enumerate(jobs)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        results, done = [None] * len(jobs), [False] * len(jobs)

        def label(i):
            return f"job {i} ({name(jobs[i])})" if name else f"job {i}"

        try:
            with tqdm(total=len(jobs), desc=desc, disable=not progress) as bar:
                for fut, res in as_completed(futures, with_results=True, raise_errors=False, loop=c.loop):
                    i = index[fut.key]
                    if fut.status == "error":
                        _, exc, tb = res
                        if isinstance(exc, KilledWorker):
                            raise JobFailed(
                                f"{desc}: {label(i)} failed: {exc.allowed_failures + 1} workers died running it"
                            ) from None
                        exc.add_note(f"in {desc}, {label(i)}, run {retries + 1} time{'s' if retries else ''}")
                        raise exc.with_traceback(tb)
                    results[i], done[i] = res, True
                    fut.release()  # the result is here now; the cluster may forget it
                    bar.update()
        finally:
            c.cancel([f for f, d in zip(futures, done) if not d] + list(args))
        missing = [i for i, d in enumerate(done) if not d]
        if missing:  # as_completed ends only when every future has; this keeps the promise explicit
            raise JobFailed(f"{desc}: no result for {', '.join(label(i) for i in missing)}")
        return results


def _value(x):
    return x


def run_jobs(
    fn, jobs, *, cluster: Cluster | None = None, desc: str, shared=None, name=None, chunk=None, progress=True
) -> list:
    """:meth:`Campaign.run` on a campaign of its own: ``fn`` over ``jobs`` on ``cluster``, in the order of ``jobs``."""
    jobs = list(jobs)
    if not jobs:
        return []
    with Campaign(cluster) as c:
        return c.run(fn, jobs, desc=desc, shared=shared, name=name, chunk=chunk, progress=progress)
