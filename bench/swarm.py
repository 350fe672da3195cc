"""Swarm throughput: MPPI swimmer-steps/s and passive-drifter particle-steps/s.

Prints one JSON object per case and writes them all to bench/results/swarm.json.

    python bench/swarm.py [--arch cpu] [--quick] [--rollout-integrator rk4]
    python bench/swarm.py --wake data/wakes/cylinder3d_re300.h5 --dtype float32

Cases: 2D and 3D gridded fields (the analytic Karman street on the default navigation grid,
0.05 D in 2D and 0.1 D in 3D), N = 1,000 and 10,000 swimmers, K = 256 samples, H = 10;
passive RK4 drifters, N = 10^4 and 10^5, 200 steps. With --wake, the same cases run in that
wake file instead (its own dimension; swimmers released at the start of its record), and
--dtype chooses the device storage (auto: as stored, e.g. float16 for the 3D LBM wake).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np


def _swarm(field, wake, n, cfg, controller, release=0.0):
    from taichinav.kernels import swarm as ksw

    c = cfg.controller
    sw = ksw.Swarm(field, n, horizon=c.horizon, samples=c.samples, dt=cfg.swimmer.dt,
                   integrator=cfg.swimmer.integrator, rollout_integrator=c.rollout_integrator,
                   controller=controller, save_every=10, n_saved=4)
    d = wake.dim
    b = np.asarray(c.bounds[:d])
    sw.set_params(c.q[:d], c.r[:d], b, c.noise_scale * b, c.temperature,
                  cfg.swimmer.success_radius, c.penalty, c.noise_correlation)
    rng = np.random.default_rng(0)
    start = np.zeros((n, d), np.float32)
    if controller == ksw.CONTROLLER_NONE:  # drifters: start upstream so they stay in the field
        start[:, 0] = rng.uniform(-1.9, 1.0, n)
        start[:, 1] = rng.uniform(-3.5, 3.5, n)
    else:
        start[:, 0] = rng.uniform(1.5, 8.0, n)
        start[:, 1] = rng.uniform(-2.5, -0.5, n)
    target = start.copy()
    target[:, 1] = rng.uniform(0.5, 2.5, n) + (100.0 if controller == ksw.CONTROLLER_NONE else 0)
    target[:, 0] = rng.uniform(1.5, 8.0, n)
    if d == 3:
        start[:, 2] = target[:, 2] = rng.uniform(0, 2, n)
    def reset():
        sw.reset(start, target, np.full(n, release, np.float32), np.arange(n, dtype=np.int32),
                 n)

    reset()
    sw.reset_to_start = reset
    return sw


def time_steps(sw, steps, repeats, reset=None):
    """Median seconds per control step over `repeats` runs of `steps` steps (after a
    compile step); `reset` restores the initial state before each run (drifters)."""
    import taichi as ti

    big = 10**6  # never time out during the benchmark
    sw.control_step(0, big, 0)  # compile
    ti.sync()
    times = []
    step = 1
    for _ in range(repeats):
        if reset is not None:
            reset()
            ti.sync()
        t0 = time.perf_counter()
        for _ in range(steps):
            sw.control_step(step, big, 0)
            step += 1
        ti.sync()
        times.append((time.perf_counter() - t0) / steps)
    return statistics.median(times), sw.count_active()


def time_drift(sw, steps, repeats):
    """Median seconds per step of passive drifters run as the run loop runs them (10 steps a
    launch), restarted from the same starts for each repeat."""
    import taichi as ti

    sw.drift(0, 1, 10**6)  # compile
    times = []
    for _ in range(repeats):
        sw.reset_to_start()
        ti.sync()
        t0 = time.perf_counter()
        for s in range(0, steps, 10):
            sw.drift(s, 10, 10**6)
        ti.sync()
        times.append((time.perf_counter() - t0) / steps)
    return statistics.median(times), sw.count_active()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", default="auto")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--rollout-integrator", default=None, choices=["euler", "rk2", "rk4"],
                    help="default: the controller default (euler; the plant is RK4)")
    ap.add_argument("--sizes", default="1000,10000")
    ap.add_argument("--drifters", default="10000,100000")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--wake", default=None, help="a wake file to run in (default: analytic)")
    ap.add_argument("--dtype", default="auto", choices=["auto", "float32", "float16"],
                    help="device storage of the wake (default: as stored)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "swarm.json"))
    args = ap.parse_args(argv)

    from taichinav.kernels import swarm as ksw

    from taichinav import config
    from taichinav.backend import runtime
    from taichinav.wake import analytic
    from taichinav.wake.file import read_wake

    arch = runtime.init(args.arch, threads=args.threads)
    cfg = config.ExperimentConfig().validate().replace(wake={"dtype": args.dtype})
    if args.rollout_integrator:
        cfg = cfg.replace(controller={"rollout_integrator": args.rollout_integrator})
    c = cfg.controller
    rows = []
    if args.wake:
        wake = read_wake(args.wake)
        wakes, dims, release = {wake.dim: wake}, [wake.dim], float(wake.t[0])
    else:
        wakes = {2: analytic.karman(), 3: analytic.karman3d()}
        dims, release = [int(d) for d in args.dims.split(",")], 0.0
    source = args.wake or "analytic"
    repeats = 3 if args.quick else 5
    from taichinav.navigation.field import to_device

    for dim in dims:
        wake = wakes[dim]
        # one device field per wake, shared by every case: a 3D LBM wake is 3-7 GB on the
        # device, and Taichi frees no field before ti.reset
        field = to_device(wake, cfg.wake.dtype)
        for n in [int(s) for s in args.sizes.split(",")]:
            sw = _swarm(field, wake, n, cfg, ksw.CONTROLLER_MPPI, release)
            steps = max(2, int(20000 / n))
            t, active = time_steps(sw, steps, repeats)
            row = dict(case="mppi", dim=dim, wake=source, dtype=args.dtype, n_swimmers=n,
                       samples=c.samples,
                       horizon=c.horizon, integrator=cfg.swimmer.integrator,
                       rollout_integrator=c.rollout_integrator, arch=arch,
                       threads=args.threads, median_s_per_step=t, active_at_end=active,
                       swimmer_steps_per_s=n / t,
                       rollout_steps_per_s=n * c.samples * c.horizon / t,
                       particle_steps_per_s=None, machine=platform.processor() or
                       platform.machine())
            print(json.dumps(row), flush=True)
            rows.append(row)
        for n in [int(s) for s in args.drifters.split(",")]:
            sw = _swarm(field, wake, n, cfg, ksw.CONTROLLER_NONE, release)
            t, active = time_drift(sw, 200, repeats)
            row = dict(case="drifters", dim=dim, wake=source, dtype=args.dtype, n_swimmers=n,
                       samples=0, horizon=0,
                       integrator=cfg.swimmer.integrator, arch=arch, threads=args.threads,
                       median_s_per_step=t, active_at_end=active, swimmer_steps_per_s=None,
                       rollout_steps_per_s=None, particle_steps_per_s=n / t,
                       machine=platform.processor() or platform.machine())
            print(json.dumps(row), flush=True)
            rows.append(row)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
