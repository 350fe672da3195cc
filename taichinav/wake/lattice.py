"""The lattice of a wake-generation run: the (cached) LBM solver of a configuration, its
initial flow, and the solver's rate measured here (``estimate``)."""

from __future__ import annotations

import time

import numpy as np

from .lbm_config import GenerateConfig, cost, flow_differences

_KERNEL_CACHE: dict = {}  # solver and sampler objects (fields + compiled kernels) by config


def _initial_velocity(cfg: GenerateConfig) -> np.ndarray:
    """(nx, ny[, nz], d) lattice velocity: uniform flow, an asymmetric kick behind the body and,
    in 3D, smooth spanwise modes of random phase (wavelengths span/k, k = 1..8)."""
    n = cfg.resolution
    shape = cfg.shape
    x = cfg.x_min + np.arange(shape[0]) / n
    y = -cfg.y_half + np.arange(shape[1]) / n
    X, Y = np.meshgrid(x, y, indexing="ij")
    u = np.zeros((*shape, cfg.dim), dtype=np.float32)
    kick = cfg.perturbation * np.exp(-((X - 1.5) ** 2 + Y ** 2) / 1.0)
    solid = X ** 2 + Y ** 2 < 0.25
    if cfg.dim == 2:
        u[..., 0] = 1.0
        u[..., 1] = kick
        u[solid] = 0.0
    else:
        rng = np.random.default_rng(cfg.seed)
        z = np.arange(shape[2]) / n
        env = np.exp(-((X - 3.0) ** 2 / 8.0 + Y ** 2 / 1.0))[..., None]
        u[..., 0] = 1.0
        u[..., 1] = kick[..., None]
        for comp in range(3):
            mod = np.zeros_like(z)
            for k in range(1, 9):
                mod += np.cos(2 * np.pi * k * z / cfg.span + rng.uniform(0, 2 * np.pi))
            u[..., comp] += (0.05 * mod / 3.0)[None, None, :] * env
        u[solid] = 0.0
    return u * cfg.u_lattice


def _solver(cfg: GenerateConfig):
    """The (cached) LBM solver of a configuration, its parameters set; and its SolverConfig."""
    from ..kernels.lbm.solver import SolverConfig, make_solver

    n = cfg.resolution
    scfg = SolverConfig(shape=cfg.shape, lattice="D2Q9" if cfg.dim == 2 else "D3Q19",
                        collision=cfg.collision, x_boundary="inflow", y_boundary="slip",
                        cylinder=(-cfg.x_min * n, cfg.y_half * n, 0.5 * n),
                        sponge_start=round((cfg.x_max - cfg.sponge - cfg.x_min) * n),
                        force_batch=cfg.steps_per_output, absorb=cfg.absorb,
                        inlet_layer=round(cfg.inlet_layer * n),
                        lateral_layer=round(cfg.lateral_layer * n),
                        streaming=cfg.streaming, storage=cfg.storage)
    key = ("solver", scfg)
    if key not in _KERNEL_CACHE:  # compile once per configuration and process
        _KERNEL_CACHE[key] = make_solver(scfg)
    solver = _KERNEL_CACHE[key]
    solver.set_params(tau=cfg.tau, u_inlet=cfg.u_lattice,
                      tau_sponge=max(cfg.tau_sponge, cfg.tau))
    return solver, scfg


def estimate(cfg: GenerateConfig, seconds: float = 5.0) -> dict:
    """``cost(cfg)`` plus the solver's rate measured here (a few steps after compiling, from
    the run's own initial state) and the wall time it implies. Writes nothing."""
    from ..backend import runtime

    runtime.require_init()
    from ..backend import device

    device.check_lbm(cfg)
    solver, _ = _solver(cfg)
    solver.initialize(_initial_velocity(cfg))
    solver.advance(2)  # compile: one kernel per direction between the two buffers
    batch = cfg.steps_per_output
    done, t0 = 0, time.perf_counter()
    while done < 2 * batch or (time.perf_counter() - t0 < seconds and done < 100 * batch):
        solver.advance(batch)
        done += batch
    wall = time.perf_counter() - t0
    out = cost(cfg)
    mlups = done * cfg.cells / wall / 1e6
    out.update(measured_steps=done, mlups=mlups, arch=runtime.current_arch(),
               estimated_seconds=out["updates"] / (mlups * 1e6))
    return out


def format_estimate(cfg: GenerateConfig, est: dict) -> str:
    """The estimate as a few lines for a person."""
    sec = int(round(est["estimated_seconds"]))
    h, m = divmod(sec // 60, 60)
    when = f"{h} h {m:02d} min" if h else (f"{m} min" if m else f"{sec} s")
    return (f"{cfg.dim}D Re={cfg.reynolds:g} at {cfg.resolution} cells/D: lattice "
            f"{'x'.join(map(str, est['lattice']))} = {est['cells'] / 1e6:.2f} M cells, "
            f"{est['steps']:,} steps over {est['simulated_time']:g} D/U, "
            f"{est['updates'] / 1e9:.1f} G cell updates\n"
            f"populations {est['population_bytes'] / 2**30:.2f} GiB, output record "
            f"{est['output_bytes'] / 2**30:.2f} GiB ({cfg.dtype})\n"
            f"measured {est['mlups']:.1f} MLUPS on {est['arch']} over {est['measured_steps']} "
            f"steps: about {when} here")


def check_state(cfg, path) -> None:
    """Refuse a checkpoint that is not a state of cfg's flow (only RECORDING_FIELDS may
    differ), with one sentence, before anything is written."""
    with np.load(path, allow_pickle=False) as z:
        stored = GenerateConfig.from_json(str(z["config"]))
    diff = flow_differences(stored, cfg)
    if diff:
        raise ValueError(f"{path} is a state of another flow ({', '.join(diff)} differ); "
                         "only the recording may change")


def load_state(solver, cfg, path) -> dict:
    """Load the populations of another run's checkpoint of the same flow as cfg into the
    solver. Returns the provenance a wake file records: the checkpoint and the state's time
    in its own run (D/U)."""
    check_state(cfg, path)
    with np.load(path, allow_pickle=False) as z:
        stored = GenerateConfig.from_json(str(z["config"]))
        solver.load_populations(z["f"], int(z["steps"]))
        return {"initial_state": str(path),
                "initial_state_time": int(z["k"]) * stored.out_interval}
