"""LBM throughput (MLUPS) for the default 2D and 3D cylinder lattices, today's two-buffer pull
step (the baseline case) beside the in-place schemes, measured in one run.

    python bench/lbm.py [--threads 2] [--arch cpu] [--quick] [--res3d 16] [--bgk]

For each lattice every scheme is built, then timed in turns (baseline, aa f32 one cell per
thread, aa f32 in lanes, aa f16s in lanes, baseline, ...; in 2D the lanes do not apply) so
that a neighbour's load on a shared machine falls on all of them alike; each time is the
median over the repeats, of an even number of steps (the in-place step alternates a
neighbour step and a local step). Prints one JSON object per case, with its speed relative
to the baseline of the same lattice, and writes them all to bench/results/lbm.json.
"""

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

# (streaming, storage, lanes): the first is the baseline case, today's two-buffer step; "auto"
# lanes are the CPU's 4 cells along z per thread in 3D (kernels/lbm/lanes.py), 1 elsewhere
SCHEMES = (("pull", "f32", 1), ("aa", "f32", 1), ("aa", "f32", "auto"), ("aa", "f16s", "auto"))


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def build(dim, collision, resolution, steps, streaming, storage, lanes):
    from taichinav.kernels.lbm.solver import SolverConfig, make_solver

    from taichinav.wake.generate import default_config

    cfg = default_config(dim, 300.0, resolution=resolution, collision=collision)
    n = cfg.resolution
    scfg = SolverConfig(shape=cfg.shape, lattice="D2Q9" if dim == 2 else "D3Q19",
                        collision=collision, cylinder=(-cfg.x_min * n, cfg.y_half * n, n / 2),
                        sponge_start=int((cfg.x_max - cfg.sponge - cfg.x_min) * n),
                        force_batch=steps, absorb=cfg.absorb,
                        inlet_layer=int(cfg.inlet_layer * n),
                        lateral_layer=int(cfg.lateral_layer * n),
                        streaming=streaming, storage=storage)
    t0 = time.perf_counter()
    s = make_solver(scfg, lanes=lanes)
    s.set_params(tau=cfg.tau, u_inlet=cfg.u_lattice)
    u = np.zeros((*cfg.shape, dim), np.float32)
    u[..., 0] = cfg.u_lattice
    s.initialize(u)
    s.advance(2)  # compile (both phases of the in-place step)
    return cfg, scfg, s, time.perf_counter() - t0


def bench_lattice(dim, collision, resolution, repeats, steps, threads, arch):
    schemes = SCHEMES if dim == 3 else [sc for sc in SCHEMES if sc[2] == 1 or sc[1] != "f32"]
    built = [build(dim, collision, resolution, steps, *sc) for sc in schemes]
    times = [[] for _ in built]
    for _ in range(repeats):
        for k, (_, _, s, _) in enumerate(built):
            t0 = time.perf_counter()
            s.advance(steps)
            times[k].append((time.perf_counter() - t0) / steps)
    out = []
    base = None
    for (cfg, scfg, s, setup), ts in zip(built, times):
        sec = float(np.median(ts))
        mlups = cfg.cells / sec / 1e6
        base = mlups if base is None else base
        out.append({"what": "lbm step (cylinder, inlet, sponge, absorbing layers, slip walls)",
                    "dim": dim, "lattice": scfg.lattice, "collision": collision,
                    "streaming": scfg.streaming, "storage": scfg.storage,
                    "lanes": getattr(s, "lanes", 1),
                    "baseline": scfg.streaming == "pull",
                    "resolution": resolution, "shape": list(cfg.shape), "cells": cfg.cells,
                    "arch": arch, "threads": threads, "median_seconds_per_step": sec,
                    "mlups": mlups, "speedup_vs_baseline": mlups / base,
                    "mlups_each": [cfg.cells / t / 1e6 for t in ts],
                    "setup_compile_seconds": setup, "repeats": repeats, "steps": steps,
                    "health": s.health()[0], "cpu": cpu_model()})
    del built
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--arch", default="cpu")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--quick", action="store_true", help="fewer repeats")
    p.add_argument("--res2d", type=int, default=20)
    p.add_argument("--res3d", type=int, default=16)
    p.add_argument("--bgk", action="store_true", help="also the BGK collision")
    p.add_argument("--only", choices=("2", "3"), default=None, help="one dimension only")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "lbm.json")
    a = p.parse_args(argv)
    from taichinav.backend import runtime

    arch = runtime.init(arch=a.arch, threads=a.threads)
    rep = 3 if a.quick else 7
    # 3D: 8 steps a sample (even: both phases of the in-place step; fewer left the lanes'
    # samples spread by a third)
    cases = [(2, "rr", a.res2d, 40), (3, "rr", a.res3d, 8)]
    if a.bgk:
        cases += [(2, "bgk", a.res2d, 40), (3, "bgk", a.res3d, 8)]
    if a.only:
        cases = [c for c in cases if c[0] == int(a.only)]
    results = []
    for dim, col, res, steps in cases:
        for r in bench_lattice(dim, col, res, rep, steps, a.threads, arch):
            print(json.dumps({k: v for k, v in r.items() if k != "mlups_each"}), flush=True)
            results.append(r)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
