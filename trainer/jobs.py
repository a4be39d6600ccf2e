"""Where independent jobs run: local processes with joblib, or a dask.distributed cluster (an
existing scheduler, or a LocalCluster started for the run).

A job is (function, args): a module-level function whose result depends only on its arguments,
and which is idempotent (it writes its result under a name that hashes its inputs and returns the
file's content when it exists): so a job that a dying worker loses is simply run again, by Dask's
scheduler on another worker, and the final table equals the serial one. The output folder must be
on storage every worker sees (a LocalCluster's workers share this machine's).
"""

import hashlib
import importlib.util
import json
from dataclasses import dataclass

from joblib import Parallel, delayed
from tqdm import tqdm

__all__ = ["Backend", "inputs_digest", "progress_bar", "run_jobs"]


def inputs_digest(doc) -> str:
    """12 hex digits of SHA-256 over a job's inputs (JSON with sorted keys), the code that runs
    it and the numeric kernels (trainer.episode_cache.code_digest, trainer.kernels): the name a
    job's result is cached under, so a changed input, source, build or library never reuses an
    old result."""
    from blurnav.trainer.episode_cache import code_digest
    from blurnav.trainer.kernels import kernel_environment

    named = {"inputs": doc, "code": code_digest(), "kernels": kernel_environment()}
    return hashlib.sha256(json.dumps(named, sort_keys=True, default=str).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class Backend:
    kind: str = "joblib"
    """'joblib' (local processes) or 'dask'."""
    workers: int = 1
    """joblib: processes; dask without a scheduler: LocalCluster worker processes."""
    scheduler: str | None = None
    """dask: address of a running scheduler, tcp://HOST:PORT."""

    def __post_init__(self):
        if self.kind not in ("joblib", "dask"):
            raise ValueError(f"backend must be 'joblib' or 'dask', got {self.kind!r}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        if self.scheduler is not None and self.kind != "dask":
            raise ValueError("--scheduler needs the dask backend")
        if self.kind == "dask" and importlib.util.find_spec("distributed") is None:
            raise ValueError(
                "the dask backend needs dask.distributed, an optional extra of blurnav: "
                "pip install 'blurnav[dask]' (or: pip install dask distributed)"
            )

    @classmethod
    def from_args(cls, args) -> "Backend":
        scheduler = getattr(args, "scheduler", None)
        kind = "dask" if scheduler else getattr(args, "backend", "joblib")
        return cls(kind, args.workers, scheduler)


def progress_bar(total: int, desc: str, progress: bool = True) -> tqdm:
    """A bar over `total` jobs (done / total, rate, time left), to share between run_jobs calls
    that are phases of one run."""
    return tqdm(total=total, desc=desc, disable=not progress, leave=False, smoothing=0.1)


def run_jobs(jobs: list, backend: Backend, desc: str, progress: bool = True, bar=None) -> list:
    """Results of `jobs` in job order. Progress goes to `bar` when given (the caller owns and
    closes it: one bar for several phases), else to a bar of its own for these jobs."""
    own = bar is None
    if own:
        bar = progress_bar(len(jobs), desc, progress)
    try:
        if backend.kind == "dask":
            return _run_dask(jobs, backend, bar)
        if backend.workers <= 1:
            it = (fn(*args) for fn, args in jobs)
        else:
            it = Parallel(n_jobs=backend.workers, return_as="generator")(
                delayed(fn)(*a) for fn, a in jobs
            )
        out = []
        for r in it:
            out.append(r)
            bar.update()
        return out
    finally:
        if own:
            bar.close()


def _run_dask(jobs: list, backend: Backend, bar) -> list:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if backend.scheduler:
        client = Client(backend.scheduler)
    else:
        cluster = LocalCluster(
            n_workers=backend.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        )
        client = Client(cluster)
    try:
        futures = [client.submit(fn, *args, pure=False) for fn, args in jobs]
        for _ in as_completed(futures):
            bar.update()
        return [f.result() for f in futures]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
