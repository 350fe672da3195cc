"""The Ray path against one process, and a scaling model from what it measures.

    python bench/ray_overhead.py [--swimmers 1200] [--map] [--nodes 1,2,4,8,16,32,64]

Cases (the main job's config, experiments/default.toml, in the default 2D wake):
- `single`: one process of 2 threads runs the swimmers in batches of 300;
- `ray`: a local Ray cluster, 2 workers of 1 thread each, the same batches.
Each runs once to warm up (kernels, the wake on the device) and once timed. The per-batch
overhead of the Ray path is the time its workers were not computing, per batch:
(workers x wall - sum of the workers' compute time) / batches, against the single process's
time per 300-swimmer batch. Also measured: the workers' start (Ray, then Taichi), the wake's
transfer through the object store, and with --map the quick reach_target map (MPC only,
--no-limit) both ways. Writes bench/results/ray.json and prints the scaling model's table
(markdown) for 1 to 64 nodes like this one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from taichinav.provenance import cpu_model  # noqa: E402


def _cfg(swimmers: int, batch: int):
    from taichinav import config

    cfg = config.load(ROOT / "experiments" / "default.toml")
    phases = cfg.scenarios.phases
    return cfg.replace(name="bench_ray", scenarios={"count": swimmers // phases},
                       run={"batch_size": batch})


def _timed_run(cfg, folder, pool=None):
    from taichinav.navigation.results import read_results
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.wake.resolve import wake_file

    for tag in ("warm", "timed"):
        out = Path(folder) / f"{tag}_{'ray' if pool else 'single'}.h5"
        t0 = time.perf_counter()
        run_experiment(cfg, out, progress=False, pool=pool, wake=wake_file(cfg.wake))
        wall = time.perf_counter() - t0
    res = read_results(out)
    return wall, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--swimmers", type=int, default=1200,
                    help="swimmers per timed run (default 1200: 4 batches of 300)")
    ap.add_argument("--batch", type=int, default=300)
    ap.add_argument("--map", action="store_true",
                    help="also time the quick reach_target map both ways")
    ap.add_argument("--nodes", default="1,2,4,8,16,32,64")
    ap.add_argument("--model-only", action="store_true",
                    help="recompute the model from bench/results/ray.json, nothing run")
    ap.add_argument("--worker-rate", type=float, default=None, metavar="STEPS_PER_S",
                    help="with --model-only: a worker's swimmer-steps/s in place of the "
                    "measured CPU worker's (e.g. a GPU's, from bench/gpu_check.sh)")
    ap.add_argument("--workers-per-node", type=int, default=None,
                    help="with --model-only: workers per node (e.g. GPUs per node)")
    args = ap.parse_args(argv)
    dest = ROOT / "bench" / "results" / "ray.json"
    if args.model_only:
        m = json.loads(dest.read_text())
        m["model"] = scaling_model(m, [int(n) for n in args.nodes.split(",")],
                                   rate=args.worker_rate, per_node=args.workers_per_node)
        print(model_table(m))
        return 0

    from taichinav.backend import runtime
    from taichinav.navigation.cluster import RayPool
    from taichinav.navigation.run_loop import load_wake_cached
    from taichinav.wake.resolve import wake_file

    runtime.init("cpu", threads=2)
    cfg = _cfg(args.swimmers, args.batch)
    wake_path = wake_file(cfg.wake)
    wake, _ = load_wake_cached(wake_path)
    out: dict = {"machine": f"{cpu_model()}, {os.cpu_count()} cores", "swimmers": args.swimmers,
                 "batch": args.batch, "config": "experiments/default.toml"}
    with tempfile.TemporaryDirectory() as tmp:
        wall_1, res_1 = _timed_run(cfg, tmp)
        n_batches = int(np.ceil(args.swimmers / args.batch))
        out["single"] = {"threads": 2, "wall_s": wall_1, "batches": n_batches,
                         "batch_s": wall_1 / n_batches,
                         "swimmer_steps_per_s": res_1.attrs["swimmer_steps"] / wall_1}
        t0 = time.perf_counter()
        pool = RayPool("local", workers=2, threads=1, arch="cpu", progress=False)
        out["worker_start_s"] = time.perf_counter() - t0
        try:
            pool_batch = pool.batch_size(args.batch, args.swimmers)
            wall_r, res_r = _timed_run(cfg, tmp, pool)
            busy_t = pool.batch_seconds[len(pool.batch_seconds) // 2:]  # the timed run's
            nb = len(busy_t)
            overhead = (pool.n_workers * wall_r - float(np.sum(busy_t))) / nb
            same = all(np.array_equal(getattr(res_1, k), getattr(res_r, k), equal_nan=True)
                       for k in ("status", "nav_time", "energy", "trajectory", "control"))
            out["ray"] = {"workers": pool.n_workers, "threads": 1, "wall_s": wall_r,
                          "batches": nb, "batch_size": pool_batch,
                          "batch_compute_s": float(np.mean(busy_t)),
                          "overhead_per_batch_s": overhead,
                          "overhead_of_single_batch": overhead / out["single"]["batch_s"],
                          "speedup_vs_single": wall_1 / wall_r,
                          "swimmer_steps_per_s": res_r.attrs["swimmer_steps"] / wall_r,
                          "same_results": bool(same)}
            # the wake through the object store: put here, get in a worker
            import ray

            @ray.remote(num_cpus=0)
            def _nbytes(w):
                return w.velocity.nbytes

            t0 = time.perf_counter()
            ref = ray.put(wake)
            nbytes = ray.get(_nbytes.remote(ref))
            out["wake_transfer"] = {"bytes": int(nbytes), "s": time.perf_counter() - t0,
                                    "note": "one node: shared memory; across nodes add the "
                                    "network time, bytes / bandwidth"}
            del ref
            if args.map:
                out["quick_map"] = _map_both_ways(pool, tmp)
        finally:
            pool.close()
    out["model"] = scaling_model(out, [int(n) for n in args.nodes.split(",")])
    dest.parent.mkdir(exist_ok=True)
    dest.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k != "model"}, indent=1))
    print(model_table(out))
    return 0


def _map_both_ways(pool, tmp):
    from taichinav import config
    from taichinav.analysis.studies import run_study

    cfg = config.load(ROOT / "experiments" / "reach_target.toml")
    times = {}
    for mode, p in (("single", None), ("ray", pool)):
        t0 = time.perf_counter()
        s = run_study(cfg, Path(tmp) / mode, quick=True, progress=False, dims=[2],
                      limit=False, pool=p)
        times[mode] = {"wall_s": time.perf_counter() - t0,
                       "swimmers": sum(r["swimmers"] for r in s["runs"].values())}
    return times


def scaling_model(m: dict, nodes: list[int], rate: float | None = None,
                  per_node: int | None = None) -> list[dict]:
    """Wall time of a job of S swimmers on N nodes like this one, each with w workers:
    start + transfer + ceil(B / (N w)) x (t_batch + overhead), B = S / batch, t_batch the
    measured compute time of a batch on one worker of one thread (or, given `rate`, the
    time a worker of that many swimmer-steps/s takes)."""
    r = m["ray"]
    w = per_node or r["workers"]
    steps_per_swimmer = m["single"]["swimmer_steps_per_s"] * m["single"]["batch_s"] / m["batch"]
    t_b = r["batch_compute_s"] * m["batch"] / r["batch_size"]  # a batch of `batch` swimmers
    if rate is not None:
        t_b = m["batch"] * steps_per_swimmer / rate
    rate_worker = m["batch"] * steps_per_swimmer / t_b  # swimmer-steps/s of one worker
    per_swimmer = t_b / m["batch"]  # a worker's seconds per swimmer (linear in the batch)
    # the batch whose overhead is 5% of its time
    b_min = r["overhead_per_batch_s"] / (0.05 * per_swimmer)
    rows = []
    for job, swimmers in (("2D reach_target map", 60_000), ("2D wake crossing x 100 seeds",
                                                           30_000)):
        for n in nodes:
            b_fit = swimmers / (2 * n * w)  # at most this, for two batches per worker
            b = int(max(1, min(max(m["batch"], np.ceil(b_min)), b_fit)))
            rounds = int(np.ceil(swimmers / (b * n * w)))
            t = m["worker_start_s"] + m["wake_transfer"]["s"] + rounds * (
                b * per_swimmer + r["overhead_per_batch_s"])
            rows.append({"job": job, "nodes": n, "workers": n * w, "wall_s": t, "batch": b,
                         "overhead_share": r["overhead_per_batch_s"] / (
                             b * per_swimmer + r["overhead_per_batch_s"]),
                         "worker_rate": rate_worker})
    return rows


def model_table(m: dict) -> str:
    lines = ["| job | nodes | workers | batch | overhead | wall (model) |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in m["model"]:
        lines.append(f"| {r['job']} | {r['nodes']} | {r['workers']} | {r['batch']} | "
                     f"{100 * r['overhead_share']:.1f}% | {r['wall_s'] / 60:.1f} min |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
