"""LBM throughput (MLUPS) for the default 2D and 3D cylinder lattices.

    python bench/lbm.py [--threads 2] [--arch cpu] [--quick]

Prints one JSON object per case and writes them all to bench/results/lbm.json.
"""

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np


def bench_case(dim, collision, resolution, repeats, steps, threads, arch):
    from taichinav.kernels.lbm.solver import LBMSolver, SolverConfig

    from taichinav.wake.generate import default_config

    cfg = default_config(dim, 300.0, resolution=resolution, collision=collision)
    n = cfg.resolution
    scfg = SolverConfig(shape=cfg.shape, lattice="D2Q9" if dim == 2 else "D3Q19",
                        collision=collision, cylinder=(-cfg.x_min * n, cfg.y_half * n, n / 2),
                        sponge_start=int((cfg.x_max - cfg.sponge - cfg.x_min) * n),
                        force_batch=steps, absorb=cfg.absorb,
                        inlet_layer=int(cfg.inlet_layer * n),
                        lateral_layer=int(cfg.lateral_layer * n))
    s = LBMSolver(scfg)
    s.set_params(tau=cfg.tau, u_inlet=cfg.u_lattice)
    u = np.zeros((*cfg.shape, dim), np.float32)
    u[..., 0] = cfg.u_lattice
    s.initialize(u)
    s.advance(2)  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        s.advance(steps)
        times.append((time.perf_counter() - t0) / steps)
    sec = float(np.median(times))
    return {"what": "lbm step (fused pull-stream + collide, cylinder, absorbing layers)",
            "dim": dim, "lattice": scfg.lattice, "collision": collision,
            "resolution": resolution, "shape": list(cfg.shape), "cells": cfg.cells,
            "arch": arch, "threads": threads, "median_seconds_per_step": sec,
            "mlups": cfg.cells / sec / 1e6, "repeats": repeats, "steps": steps,
            "cpu": platform.processor() or platform.machine()}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--arch", default="cpu")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--quick", action="store_true", help="fewer repeats")
    p.add_argument("--res2d", type=int, default=20)
    p.add_argument("--res3d", type=int, default=12)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "lbm.json")
    a = p.parse_args(argv)
    from taichinav.backend import runtime

    arch = runtime.init(arch=a.arch, threads=a.threads)
    rep = 3 if a.quick else 5
    cases = [(2, "rr", a.res2d, 40), (2, "bgk", a.res2d, 40), (3, "rr", a.res3d, 10),
             (3, "bgk", a.res3d, 10)]
    results = []
    for dim, col, res, steps in cases:
        r = bench_case(dim, col, res, rep, steps, a.threads, arch)
        print(json.dumps(r), flush=True)
        results.append(r)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
