"""Batches on a Ray cluster: a pool of workers, each one Taichi runtime for the life of a job.

Ray schedules; we do not. The driver (this process) plans the batches as a single process
would, hands them to worker actors (two in flight each, so that a worker never waits for the
driver), and alone writes the results file, batch by batch, as `run_experiment` always does.
Random numbers are keyed by scenario row, so a batch's outcome does not depend on the worker
that ran it: the file is the one a single process makes with the same seed, and `--resume`
works across the two.

A worker that dies mid-batch (killed, out of memory, its node lost) is replaced and its
batches run again elsewhere; nothing is written twice because only the driver writes.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from .cluster_connect import connect, connect_timeout_s
from .run_loop import RunError

START_TIMEOUT_S = 180.0  # a worker imports Taichi, initialises it and answers within this
IN_FLIGHT = 2  # batches queued per worker


def _ray():
    try:
        import ray
    except ImportError:
        raise RunError("--ray needs Ray, which is not installed: pip install "
                       "'taichinav[ray]'") from None
    return ray


class _Worker:
    """One Ray actor: one Taichi runtime, its compiled kernels, the wakes it loaded and a
    Navigator per (config, wake), reused over every batch of the job."""

    def __init__(self, arch: str, threads: int):
        from ..backend import runtime

        self.arch = runtime.init(arch, threads=threads)
        self.navigators: dict = {}
        self.shipped: dict = {}  # (sha256, no_slip): a shipped wake, its ghosts made once

    def info(self) -> dict:
        return {"pid": os.getpid(), "host": socket.gethostname(), "arch": self.arch}

    def _navigator(self, job: dict):
        from .navigator import Navigator, load_wake_cached

        key = (job["config"].to_toml(), job["wake_sha"], job["batch_size"], job["window"])
        nav = self.navigators.get(key)
        if nav is None:
            if job["wake_ref"] is not None:  # shipped through the object store
                import ray

                ship = (job["wake_sha"], job["config"].wake.no_slip)
                if ship not in self.shipped:
                    while len(self.shipped) >= 2:  # bounded memory: the last two wakes
                        self.shipped.pop(next(iter(self.shipped)))
                    wake = ray.get(job["wake_ref"][0])
                    self.shipped[ship] = wake.no_slip() if ship[1] else wake
                wake = self.shipped[ship]
            else:
                path = Path(job["wake_path"])
                if not path.exists():
                    raise RunError(f"the Ray worker on {self.info()['host']} cannot read the "
                                   f"wake file {path}; put it where every node can read it "
                                   "or pass --ship-wake")
                wake, sha = load_wake_cached(path, no_slip=job["config"].wake.no_slip)
                if sha != job["wake_sha"]:
                    raise RunError(f"the Ray worker on {self.info()['host']} reads another "
                                   f"wake at {path} than the driver; pass --ship-wake")
            nav = Navigator(job["config"], wake, batch_size=job["batch_size"],
                            window=job["window"])
            self.navigators[key] = nav
        return nav

    def run(self, job: dict, batch):
        from .navigator import compute_batch

        t0 = time.perf_counter()
        out = compute_batch(self._navigator(job), batch)
        out["worker_seconds"] = time.perf_counter() - t0
        return out


class RayPool:
    """Worker actors on a Ray cluster for the life of one CLI command (a study's many runs
    reuse them).

    address : "local" starts a cluster on this machine (stopped at close), "auto" joins the
        one `ray start` made, anything else is a cluster address (host:port or ray://...)
    workers : at most this many workers (default: as many as the cluster's CPUs hold at
        `threads` each, or its GPUs with arch "cuda")
    threads : CPU threads per worker (its Taichi runtime's), default 1
    ship_wake : send the wake through Ray's object store instead of having every worker read
        it from its path (for nodes without a shared filesystem)
    connect_timeout : seconds to wait for the cluster at an address (not "local") before
        giving up with one sentence (default: $TAICHINAV_RAY_TIMEOUT, else 30)
    """

    def __init__(self, address: str = "local", workers: int | None = None,
                 threads: int | None = None, arch: str = "auto", ship_wake: bool = False,
                 progress: bool = True, connect_timeout: float | None = None):
        timeout = connect_timeout_s(connect_timeout)
        ray = _ray()
        self.ray = ray
        self.threads = int(threads or 1)
        self.ship_wake = ship_wake
        self.progress = progress
        self.requested_arch = arch
        if workers is not None and workers < 1:
            raise RunError(f"--workers must be at least 1, got {workers}")
        self._own_cluster = address == "local"
        try:
            if ray.is_initialized():
                self._own_cluster = False
            elif self._own_cluster:
                ray.init(include_dashboard=False, log_to_driver=False,
                         logging_level="ERROR", configure_logging=True)
            else:
                connect(ray, address, timeout, progress)
        except (ConnectionError, RuntimeError, ValueError) as e:
            if isinstance(e, RunError):
                raise
            raise RunError(f"cannot reach a Ray cluster at {address!r} (is `ray start --head` "
                           f"running there?): {str(e).splitlines()[0]}") from None
        res = ray.cluster_resources()
        cpus, gpus = float(res.get("CPU", 0)), float(res.get("GPU", 0))
        self.num_gpus = 1 if arch == "cuda" else 0
        if self.num_gpus and gpus < 1:
            self.close()
            raise RunError("--arch cuda asks every Ray worker for a GPU, but the cluster has "
                           "none; use --arch cpu (or auto), or add GPU nodes")
        if self.threads > cpus:
            self.close()
            raise RunError(f"--threads {self.threads} per worker, but the Ray cluster has "
                           f"{cpus:g} CPUs in all")
        fit = int(gpus) if self.num_gpus else int(cpus // self.threads)
        self.n_workers = max(1, min(workers or fit, fit))
        self.restarts = 0
        self.batch_seconds: list[float] = []  # each finished batch's compute time on its worker
        self.max_restarts = 2 * self.n_workers + 2
        self._actor_cls = ray.remote(_Worker).options(
            num_cpus=self.threads, num_gpus=self.num_gpus, max_restarts=0,
            max_task_retries=0)
        self.workers: list[dict] = []
        self._start([self._spawn() for _ in range(self.n_workers)])
        arches = sorted({w["arch"] for w in self.workers})
        self.arch = arches[0] if len(arches) == 1 else "+".join(arches)
        self._wake_refs: dict = {}
        if progress:
            hosts = len({w["host"] for w in self.workers})
            print(f"ray: {self.n_workers} workers ({self.threads} thread"
                  f"{'s' if self.threads > 1 else ''} each, {self.arch}) on {hosts} node"
                  f"{'s' if hosts > 1 else ''}", file=sys.stderr)

    # ---- workers ----------------------------------------------------------------------
    def _spawn(self):
        return self._actor_cls.remote(self.requested_arch, self.threads)

    def _start(self, actors) -> list[dict]:
        """Wait for new actors to answer; one sentence if one cannot start."""
        ray = self.ray
        refs = [a.info.remote() for a in actors]
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=START_TIMEOUT_S)
        if len(ready) < len(refs):
            self.close()
            raise RunError(f"{len(refs) - len(ready)} of {len(refs)} Ray workers did not start "
                           f"within {START_TIMEOUT_S:.0f} s (each asks for {self.threads} "
                           f"CPU{'s' if self.threads > 1 else ''}"
                           + (" and a GPU" if self.num_gpus else "") + "; the cluster has "
                           f"{ray.cluster_resources()}")
        out = []
        for a, r in zip(actors, refs):
            try:
                info = ray.get(r)
            except ray.exceptions.RayError as e:
                self.close()
                raise RunError(f"a Ray worker could not start: {_cause(e)}") from None
            w = {"actor": a, **info}
            self.workers.append(w)
            out.append(w)
        return out

    def _replace(self, w: dict) -> dict:
        self.workers.remove(w)
        try:
            self.ray.kill(w["actor"])
        except Exception:  # noqa: BLE001 - it is already gone
            pass
        self.restarts += 1
        if self.restarts > self.max_restarts:
            raise RunError(f"Ray workers keep dying ({self.restarts} lost); see the Ray logs "
                           "under /tmp/ray/session_latest/logs")
        return self._start([self._spawn()])[0]

    @property
    def alive(self) -> int:
        return len(self.workers)

    def batch_size(self, configured: int, n_rows: int) -> int:
        """The configured batch, split so that every worker gets at least two (results do
        not depend on the batch size)."""
        per = int(np.ceil(n_rows / (IN_FLIGHT * self.n_workers)))
        return max(1, min(configured, per))

    def _wake_ref(self, wake, sha):
        if sha not in self._wake_refs:
            self._wake_refs[sha] = self.ray.put(wake)
        return [self._wake_refs[sha]]  # nested: a worker fetches it once, not per call

    # ---- a job ------------------------------------------------------------------------
    def run(self, cfg, wake_path, wake, wake_sha, batch_size, window, batches, progress=True):
        """Run batches on the workers; yield (batch, outcome) in the order they finish."""
        from tqdm import tqdm

        ray = self.ray
        job = {"config": cfg, "wake_path": str(Path(wake_path).resolve()), "wake_sha": wake_sha,
               "wake_ref": self._wake_ref(wake, wake_sha) if self.ship_wake else None,
               "batch_size": int(batch_size), "window": window}
        if progress and self.progress:  # where the workers get the wake, and how much it is
            size = f"{wake.velocity.nbytes / 2**20:,.0f} MiB"
            print(f"ray: the wake ({size}) goes to the workers "
                  + ("through Ray's object store" if self.ship_wake else
                     f"from {job['wake_path']} (each worker reads it; --ship-wake if the "
                     "nodes do not share it)"), file=sys.stderr)
        pending = deque(batches)
        inflight: dict = {}  # ref -> (worker, batch)
        last_target: dict = {}  # worker pid -> target of its last batch (its time to go)
        bar = tqdm(total=sum(len(b) for b in batches), desc=f"{cfg.name} on ray",
                   unit="swimmer", disable=not (progress and self.progress), file=sys.stderr,
                   dynamic_ncols=True)
        steps, t0 = 0, time.perf_counter()

        def submit(w):
            if not pending:
                return
            # a worker keeps its target's time to go: give it more of the same target
            tgt = last_target.get(w["pid"])
            k = next((i for i, b in enumerate(pending)
                      if tgt is not None and np.array_equal(b.target[0], tgt)), 0)
            batch = pending[k]
            del pending[k]
            last_target[w["pid"]] = batch.target[0]
            inflight[w["actor"].run.remote(job, batch)] = (w, batch)

        try:
            for w in list(self.workers):
                for _ in range(IN_FLIGHT):
                    submit(w)
            while inflight:
                done, _ = ray.wait(list(inflight), num_returns=1)
                w, batch = inflight.pop(done[0])
                try:
                    outcome = ray.get(done[0])
                except ray.exceptions.RayActorError:
                    # the worker died: every batch it held goes back to the queue
                    lost = [batch] + [b for r, (ww, b) in list(inflight.items()) if ww is w]
                    for r in [r for r, (ww, _) in inflight.items() if ww is w]:
                        inflight.pop(r)
                    pending.extendleft(reversed(lost))
                    if w in self.workers:
                        nw = self._replace(w)
                        for _ in range(IN_FLIGHT):
                            submit(nw)
                    bar.set_postfix(workers=self.alive, lost=self.restarts, refresh=True)
                    continue
                except ray.exceptions.RayTaskError as e:
                    raise _reraise(e) from None
                submit(w)
                steps += outcome["swimmer_steps"]
                self.batch_seconds.append(outcome.pop("worker_seconds"))
                bar.update(len(batch))
                bar.set_postfix_str(f"{steps / max(time.perf_counter() - t0, 1e-9):,.0f} "
                                    f"swimmer-steps/s, {self.alive} workers"
                                    + (f", {self.restarts} lost" if self.restarts else ""))
                yield batch, outcome
        finally:
            bar.close()
            for r in inflight:  # an interrupted job: drop what the workers still queue
                try:
                    ray.cancel(r, force=False)
                except Exception:  # noqa: BLE001 - already finished or its worker gone
                    pass

    def close(self) -> None:
        ray = self.ray
        for w in getattr(self, "workers", []):
            try:
                ray.kill(w["actor"])
            except Exception:  # noqa: BLE001
                pass
        self.workers = []
        if self._own_cluster and ray.is_initialized():
            ray.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _cause(e) -> str:
    c = getattr(e, "cause", None)
    if c is not None and str(c):
        return str(c).strip().splitlines()[-1]
    return str(e).strip().splitlines()[-1]


def _reraise(e):
    """A worker's own error (a bad config, an unreadable wake) as the driver's one sentence."""
    c = getattr(e, "cause", None)
    if isinstance(c, (RunError, ValueError, OSError)):
        return c
    return RunError(f"a Ray worker failed: {_cause(e)}")


def pool_from_args(args):
    """The RayPool that --ray / --workers / --ship-wake ask for, or None."""
    address = getattr(args, "ray", None)
    if address is None:
        if getattr(args, "workers", None) is not None or getattr(args, "ship_wake", False):
            raise RunError("--workers and --ship-wake go with --ray")
        if getattr(args, "ray_timeout", None) is not None:
            raise RunError("--ray-timeout goes with --ray ADDRESS")
        return None
    return RayPool(address, workers=args.workers, threads=args.threads, arch=args.arch,
                   ship_wake=args.ship_wake, progress=not args.quiet,
                   connect_timeout=getattr(args, "ray_timeout", None))
