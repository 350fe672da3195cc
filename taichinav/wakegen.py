"""Wake generation: a cylinder wake from the lattice-Boltzmann solver, written as a wake file.

The run loop alone owns time, output cadence, checkpoints and health checks; the kernels
(``taichinav.kernels.lbm``) only step, sample and reduce.

Units: lengths in D, velocities in U, time in D/U. The lattice has ``resolution`` cells per D
and an inlet speed ``u_lattice = out_interval * resolution / steps_per_output`` chosen so that
an output interval is a whole number of steps and Ma = u_lattice / c_s <= ``mach``.

Typical use::

    path = ensure_default_wake(dim=2, re=300.0)   # generates once (~minutes), then cached

    python -m taichinav.wakegen --dim 3 --re 300 --resume     # or: taichinav wake generate
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .paths import data_dir
from .provenance import code_version
from .wakediag import force_diagnostics, near_wake_spanwise
from .wakefile import Wake, WakeWriter

CS = 1.0 / math.sqrt(3.0)
CHECKPOINT_VERSION = 1
_KERNEL_CACHE: dict = {}  # solver and sampler objects (fields + compiled kernels) by config


class InstabilityError(RuntimeError):
    """The solver produced non-finite values or runaway velocities."""


@dataclass(frozen=True)
class GenerateConfig:
    """Everything that defines a generated wake (host units: D, U, D/U).

    Attributes
    ----------
    dim : 2 or 3
    reynolds : U D / nu
    resolution : lattice cells per D
    mach : upper bound of the lattice Mach number u_lattice / c_s
    x_min, x_max : streamwise extent of the lattice, D (cylinder centre at 0)
    y_half : lattice spans y in [-y_half, y_half], D (blockage 1 / (2 y_half))
    span : spanwise period, D (3D)
    sponge : width of the outlet sponge, D
    tau_sponge : relaxation time reached at the outlet
    absorb : peak rate of relaxation to the free stream in the absorbing layers, per step
    inlet_layer, lateral_layer : widths of the absorbing layers after the inlet and along the
        lateral walls, D
    spinup : simulated time before recording starts, D/U
    record : recorded window, D/U (snapshots at spinup + k out_interval, k = 0..n)
    out_interval : time between snapshots, D/U
    out_spacing : output grid spacing, D
    region : (x0, x1, y0, y1) output region, D; the whole span in 3D
    collision : "rr" (recursive regularized) or "bgk"
    perturbation : amplitude of the initial perturbation, U
    seed : seed of the 3D spanwise perturbation
    dtype : "float32" or "float16" for the output velocity
    """

    dim: int
    reynolds: float = 300.0
    resolution: int = 20
    mach: float = 0.15
    x_min: float = -10.0
    x_max: float = 20.0
    y_half: float = 12.0
    span: float = 4.0
    sponge: float = 4.0
    tau_sponge: float = 0.8
    absorb: float = 0.1
    inlet_layer: float = 2.0
    lateral_layer: float = 2.0
    spinup: float = 40.0
    record: float = 60.0
    out_interval: float = 0.05
    out_spacing: float = 0.05
    region: tuple = (-2.0, 12.0, -4.0, 4.0)
    collision: str = "rr"
    perturbation: float = 0.3
    seed: int = 0
    dtype: str = "float32"

    # ---------------------------------------------------------------- derived
    @property
    def steps_per_output(self) -> int:
        u_max = self.mach * CS
        return max(1, math.ceil(self.out_interval * self.resolution / u_max - 1e-9))

    @property
    def u_lattice(self) -> float:
        return self.out_interval * self.resolution / self.steps_per_output

    @property
    def nu_lattice(self) -> float:
        return self.u_lattice * self.resolution / self.reynolds

    @property
    def tau(self) -> float:
        return 0.5 + 3.0 * self.nu_lattice

    @property
    def shape(self) -> tuple:
        n = self.resolution
        nx = round((self.x_max - self.x_min) * n) + 1
        ny = round(2 * self.y_half * n) + 1
        if self.dim == 2:
            return (nx, ny)
        return (nx, ny, round(self.span * n))

    @property
    def cells(self) -> int:
        return int(np.prod(self.shape))

    @property
    def dt(self) -> float:
        """Time step, D/U."""
        return self.u_lattice / self.resolution

    @property
    def n_spinup(self) -> int:
        """Output intervals before the first snapshot."""
        return round(self.spinup / self.out_interval)

    @property
    def n_record(self) -> int:
        """Snapshots in the file."""
        return round(self.record / self.out_interval) + 1

    def output_axes(self) -> list[np.ndarray]:
        x0, x1, y0, y1 = self.region
        h = self.out_spacing
        ax = [x0 + h * np.arange(round((x1 - x0) / h) + 1),
              y0 + h * np.arange(round((y1 - y0) / h) + 1)]
        if self.dim == 3:
            ax.append(h * np.arange(round(self.span / h)))
        return ax

    def validate(self) -> None:
        if self.dim not in (2, 3):
            raise ValueError(f"--dim must be 2 or 3, got {self.dim}")
        if not self.reynolds > 0:
            raise ValueError(f"--re must be positive, got {self.reynolds}")
        if self.resolution < 4:
            raise ValueError(f"--resolution must be at least 4 cells per D, got {self.resolution}")
        for flag, v in (("--out-interval", self.out_interval),
                        ("--out-spacing", self.out_spacing), ("--span", self.span)):
            if not v > 0:
                raise ValueError(f"{flag} must be positive, got {v}")
        if not 0 < self.mach <= 0.4:
            raise ValueError(f"--mach must lie in (0, 0.4], got {self.mach}")
        if self.tau <= 0.5005:
            raise ValueError(f"relaxation time {self.tau:.5f} is too close to 0.5 for Re="
                             f"{self.reynolds:g} at {self.resolution} cells per D; raise "
                             "--resolution or --mach")
        if self.spinup < 0 or self.record <= 0:
            raise ValueError("--spinup must be >= 0 and --record > 0")
        x0, x1, y0, y1 = self.region
        if not (self.x_min < x0 < x1 < self.x_max - self.sponge and -self.y_half < y0 < y1
                < self.y_half):
            raise ValueError(f"output region {self.region} must lie inside the lattice "
                             f"x in ({self.x_min}, {self.x_max - self.sponge}) (before the "
                             f"sponge), y in ({-self.y_half}, {self.y_half})")
        if self.dim == 3 and abs(self.span / self.out_spacing - round(self.span /
                                                                     self.out_spacing)) > 1e-6:
            raise ValueError(f"span {self.span} is not a multiple of the output spacing "
                             f"{self.out_spacing}")
        if self.dtype not in ("float32", "float16"):
            raise ValueError(f"--dtype must be float32 or float16, got {self.dtype}")

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> GenerateConfig:
        d = json.loads(text)
        d["region"] = tuple(d["region"])
        return cls(**d)


def default_config(dim: int, re: float = 300.0, **overrides) -> GenerateConfig:
    """Default configuration for a dimension (docs/wake.md gives the measured accuracy).

    2D: 20 cells per D, lattice x in [-10, 20], y in [-12, 12] (blockage 4.2%), 40 D/U of
    spin-up, 60 D/U recorded, output 0.05 D every 0.05 D/U, float32.
    3D: 12 cells per D, x in [-10, 17], y in [-10, 10] (blockage 5%), span 4 D, 50 D/U of
    spin-up, 60 D/U recorded, output 0.1 D every 0.05 D/U, float16 (about 3 GB).
    """
    if dim == 2:
        base = {"dim": 2, "reynolds": float(re)}
    elif dim == 3:
        # the inlet 10 D upstream, as in 2D: at -6 D the inlet layer pins the free stream
        # where the body still slows it, and Cd rises 4% (2D, 12 cells/D: 1.489 against
        # 1.430; the lateral walls at 10 or 12 D make no difference). 50 D/U of spin-up: the
        # record's two halves then give the same mean Cd (1.370, 1.364: `wake info`).
        base = {"dim": 3, "reynolds": float(re), "resolution": 12, "x_min": -10.0,
                "x_max": 17.0, "y_half": 10.0, "sponge": 3.0, "spinup": 50.0,
                "out_spacing": 0.1, "dtype": "float16"}
    else:
        raise ValueError(f"--dim must be 2 or 3, got {dim}")
    base.update({k: v for k, v in overrides.items() if v is not None})
    return GenerateConfig(**base)


# ------------------------------------------------------------------- cache paths
def default_wake_path(dim: int, re: float) -> Path:
    """Cache path of the default wake, e.g. data/wakes/cylinder2d_re300.h5."""
    return data_dir() / "wakes" / f"cylinder{int(dim)}d_re{float(re):g}.h5"


def output_path(cfg: GenerateConfig) -> Path:
    """Where `wake generate` writes without --out: the default wake's cache path for the
    default settings, that path with _n<cells/D> for another resolution; any other change
    must be named with --out, so that a one-off run never replaces the default wake."""
    base = default_config(cfg.dim, cfg.reynolds)
    path = default_wake_path(cfg.dim, cfg.reynolds)
    if cfg == base:
        return path
    if cfg == dataclasses.replace(base, resolution=cfg.resolution):
        return path.with_name(f"{path.stem}_n{cfg.resolution}{path.suffix}")
    changed = [f.name for f in dataclasses.fields(cfg)
               if getattr(cfg, f.name) != getattr(base, f.name) and f.name != "resolution"]
    raise ValueError(f"settings other than the default wake's ({', '.join(changed)}) need "
                     "--out FILE, so that the default wake's cache is not replaced")


def ensure_default_wake(dim: int = 2, re: float = 300.0, progress: bool = True) -> Path:
    """Return the default wake's path, generating it first if it is not cached."""
    path = default_wake_path(dim, re)
    if path.exists():
        _warn_if_stale(path, default_config(dim, re))
        return path
    from . import runtime

    if runtime.current_arch() is None:
        runtime.init()
    generate(default_config(dim, re), path, resume=True, progress=progress)
    return path


def _warn_if_stale(path: Path, cfg: GenerateConfig) -> None:
    """A cached default wake made by older default settings is still used (remaking a 3D
    wake takes an hour or more), but never silently: results record its hash either way."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            made = f.attrs.get("generate_config")
    except OSError:
        return
    if made is None:
        return
    made = GenerateConfig.from_json(made.decode() if isinstance(made, bytes) else made)
    if made != cfg:
        changed = [f.name for f in dataclasses.fields(cfg)
                   if getattr(made, f.name) != getattr(cfg, f.name)]
        print(f"taichinav: warning: the cached default wake {path} was made with older default "
              f"settings ({', '.join(changed)} differ); using it. Delete it, or run `taichinav "
              f"wake generate --dim {cfg.dim} --re {cfg.reynolds:g}` after moving it, to make "
              "the current default", file=sys.stderr)


# ---------------------------------------------------------------------- helpers
def running_strouhal(time_: np.ndarray, cl: np.ndarray, window: float = 30.0) -> float:
    """St from upward zero crossings of Cl - mean over the last ``window`` D/U (nan if < 2)."""
    if len(time_) < 8:
        return float("nan")
    sel = time_ >= time_[-1] - window
    t, c = time_[sel], cl[sel] - cl[sel].mean()
    up = np.nonzero((c[:-1] < 0) & (c[1:] >= 0))[0]
    if len(up) < 3 or np.ptp(c) < 1e-3:
        return float("nan")
    tc = t[up] - c[up] * (t[up + 1] - t[up]) / (c[up + 1] - c[up])
    return float((len(tc) - 1) / (tc[-1] - tc[0]))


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


def _source_text(cfg: GenerateConfig, arch: str) -> str:
    lat = "D2Q9" if cfg.dim == 2 else "D3Q19"
    return (f"taichinav {code_version()} lattice-Boltzmann {lat}, collision {cfg.collision}, "
            f"{cfg.resolution} cells/D, u_lattice {cfg.u_lattice:.5f} (Ma "
            f"{cfg.u_lattice / CS:.3f}), tau {cfg.tau:.5f}, Bouzidi cylinder, equilibrium "
            f"inlet, extrapolated outlet with {cfg.sponge:g} D sponge, absorbing layers "
            f"({cfg.inlet_layer:g} D inlet, {cfg.lateral_layer:g} D lateral, rate "
            f"{cfg.absorb:g}), slip lateral walls at y=+-{cfg.y_half:g}, lattice x in "
            f"[{cfg.x_min:g}, {cfg.x_max:g}], spin-up "
            f"{cfg.spinup:g} D/U, arch {arch}")


def _atomic_savez(path: Path, **arrays) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def work_dir(out: Path) -> Path:
    """Where a run keeps its checkpoint and the partial record: ``<out>.work/``."""
    return out.with_name(out.name + ".work")


def checkpoint_path(out: Path) -> Path:
    """The resumable state of an unfinished run of ``out``."""
    return work_dir(out) / "checkpoint.npz"


def _solver(cfg: GenerateConfig):
    """The (cached) LBM solver of a configuration, its parameters set; and its SolverConfig."""
    from .kernels.lbm.solver import LBMSolver, SolverConfig

    n = cfg.resolution
    scfg = SolverConfig(shape=cfg.shape, lattice="D2Q9" if cfg.dim == 2 else "D3Q19",
                        collision=cfg.collision, x_boundary="inflow", y_boundary="slip",
                        cylinder=(-cfg.x_min * n, cfg.y_half * n, 0.5 * n),
                        sponge_start=round((cfg.x_max - cfg.sponge - cfg.x_min) * n),
                        force_batch=cfg.steps_per_output, absorb=cfg.absorb,
                        inlet_layer=round(cfg.inlet_layer * n),
                        lateral_layer=round(cfg.lateral_layer * n))
    key = ("solver", scfg)
    if key not in _KERNEL_CACHE:  # compile once per configuration and process
        _KERNEL_CACHE[key] = LBMSolver(scfg)
    solver = _KERNEL_CACHE[key]
    solver.set_params(tau=cfg.tau, u_inlet=cfg.u_lattice,
                      tau_sponge=max(cfg.tau_sponge, cfg.tau))
    return solver, scfg


def cost(cfg: GenerateConfig) -> dict:
    """What a run of ``cfg`` costs, from its configuration alone: lattice, steps, updates,
    memory of the populations and size of the output record."""
    q = 9 if cfg.dim == 2 else 19
    steps = (cfg.n_spinup + cfg.n_record - 1) * cfg.steps_per_output
    out_nodes = int(np.prod([len(a) for a in cfg.output_axes()]))
    return {"lattice": list(cfg.shape), "cells": cfg.cells, "steps": steps,
            "updates": steps * cfg.cells,
            "population_bytes": 2 * q * 4 * cfg.cells,  # two buffers of Q float32 per cell
            "output_bytes": cfg.n_record * out_nodes * cfg.dim * np.dtype(cfg.dtype).itemsize,
            "simulated_time": cfg.spinup + cfg.record}


def estimate(cfg: GenerateConfig, seconds: float = 5.0) -> dict:
    """``cost(cfg)`` plus the solver's rate measured here (a few steps after compiling, from
    the run's own initial state) and the wall time it implies. Writes nothing."""
    from . import runtime

    runtime.require_init()
    from . import device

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


# ------------------------------------------------------------------------ run
class _Run:
    """One generation run; holds the solver, the partial record and the force history."""

    def __init__(self, cfg: GenerateConfig, out: Path, checkpoint_every: float, progress: bool):
        import h5py

        from . import runtime
        from .kernels.lbm.sample import GridSampler

        runtime.require_init()
        self.arch = runtime.current_arch()
        self.cfg, self.out, self.progress = cfg, out, progress
        self.checkpoint_every = checkpoint_every
        self.wdir = work_dir(out)
        self.wdir.mkdir(parents=True, exist_ok=True)
        self.ckpt = checkpoint_path(out)
        n = cfg.resolution
        shape = cfg.shape
        self.solver, scfg = _solver(cfg)
        axes = cfg.output_axes()
        self.axes = axes
        origin = [(axes[0][0] - cfg.x_min) * n, (axes[1][0] + cfg.y_half) * n]
        spacing = [cfg.out_spacing * n] * 2
        if cfg.dim == 3:
            origin.append(0.0)
            spacing.append(cfg.out_spacing * n)
        skey = ("sampler", scfg, tuple(len(a) for a in axes), tuple(origin), tuple(spacing),
                cfg.u_lattice)
        if skey not in _KERNEL_CACHE:
            _KERNEL_CACHE[skey] = GridSampler(self.solver.vel, [len(a) for a in axes], origin,
                                              spacing, scale=1.0 / cfg.u_lattice,
                                              periodic_z=True)
        self.sampler = _KERNEL_CACHE[skey]
        self.force_scale = 1.0 / (0.5 * cfg.u_lattice ** 2 * n * (shape[2] if cfg.dim == 3
                                                                 else 1))
        self.record_path = self.wdir / "record.h5"
        self.k = 0  # output intervals done
        self.diag_t: list[float] = []
        self.diag_f: list[np.ndarray] = []
        self.n_rec = 0
        self._h5 = h5py
        self.rec = None

    # ------------------------------------------------------------ persistence
    def _open_record(self, fresh: bool) -> None:
        cfg = self.cfg
        shape = (cfg.n_record, *(len(a) for a in self.axes), cfg.dim)
        if fresh or not self.record_path.exists():
            self.rec = self._h5.File(self.record_path, "w")
            self.rec.create_dataset("velocity", shape=shape, dtype=cfg.dtype,
                                    chunks=(1, *shape[1:]))
        else:
            self.rec = self._h5.File(self.record_path, "r+")
            if tuple(self.rec["velocity"].shape) != shape:
                raise ValueError(f"{self.record_path}: partial record has shape "
                                 f"{self.rec['velocity'].shape}, expected {shape}")

    def warm_up(self) -> None:
        """Compile every kernel the run will need now, so that a long run never compiles
        (nor re-reads kernel source) hours later."""
        cur = self.solver.cur
        for buf in (1 - cur, cur):  # both buffers: kernels are specialised per field
            self.solver.cur = buf
            self.solver.health()
            self.solver._macro(self.solver.f[buf])
        self.sampler.sample()

    def start_fresh(self) -> None:
        self.solver.initialize(_initial_velocity(self.cfg))
        self._open_record(fresh=True)

    def load_checkpoint(self) -> bool:
        if not self.ckpt.exists():
            return False
        with np.load(self.ckpt, allow_pickle=False) as z:
            if int(z["version"]) != CHECKPOINT_VERSION:
                raise ValueError(f"{self.ckpt}: checkpoint version {int(z['version'])} is not "
                                 f"{CHECKPOINT_VERSION}; delete {self.wdir} to start over")
            stored = GenerateConfig.from_json(str(z["config"]))
            if stored != self.cfg:
                raise ValueError(f"{self.ckpt}: checkpoint was made with a different "
                                 f"configuration; delete {self.wdir} to start over")
            self.solver.load_populations(z["f"], int(z["steps"]))
            self.k = int(z["k"])
            self.n_rec = int(z["n_rec"])
            self.diag_t = list(z["diag_t"])
            self.diag_f = list(z["diag_f"])
        self._open_record(fresh=False)
        return True

    def save_checkpoint(self) -> None:
        self.check_health()
        self.rec.flush()
        _atomic_savez(self.ckpt, version=np.int64(CHECKPOINT_VERSION),
                      config=np.array(self.cfg.to_json()), f=self.solver.populations(),
                      steps=np.int64(self.solver.steps_done), k=np.int64(self.k),
                      n_rec=np.int64(self.n_rec), diag_t=np.asarray(self.diag_t, np.float64),
                      diag_f=np.asarray(self.diag_f, np.float64).reshape(-1, self.cfg.dim))

    def check_health(self) -> None:
        bad, umax, _ = self.solver.health()
        if bad or umax > 0.5:
            t = self.k * self.cfg.out_interval
            what = (f"{bad} cells with non-finite or non-positive density" if bad else
                    f"velocity {umax / self.cfg.u_lattice:.2f} U (lattice {umax:.3f})")
            raise InstabilityError(
                f"the lattice-Boltzmann solver became unstable at t = {t:.2f} D/U ({what}); "
                f"the last good checkpoint is kept at {self.ckpt} (if any); rerun with a "
                "finer --resolution or a lower --mach")

    # -------------------------------------------------------------------- loop
    def run(self, stop_at: int | None = None) -> dict:
        cfg = self.cfg
        total = cfg.n_spinup + cfg.n_record - 1  # intervals until the last snapshot
        spo = cfg.steps_per_output
        cells = cfg.cells
        bar = None
        if self.progress:
            from tqdm import tqdm

            tty = sys.stderr.isatty()
            bar = tqdm(total=round(total * cfg.out_interval, 2), initial=round(
                self.k * cfg.out_interval, 2), unit="D/U", mininterval=0.5 if tty else 60.0,
                desc=f"wake {cfg.dim}D Re={cfg.reynolds:g}", dynamic_ncols=True,
                bar_format="{l_bar}{bar}| t={n:.2f}/{total:.0f} D/U [{elapsed}<{remaining}"
                           "{postfix}]")
        last_ckpt = time.monotonic()
        tick_t, tick_k = time.monotonic(), self.k
        start_t, start_k = tick_t, self.k
        mlups = float("nan")
        health_every = max(1, round(1.0 / cfg.out_interval))
        try:
            if self.k == 0 and cfg.n_spinup == 0 and self.n_rec == 0:
                self._record_snapshot()
            end = total if stop_at is None else min(total, int(stop_at))
            while self.k < end:
                forces = self.solver.advance(spo)
                self.k += 1
                fmean = forces.mean(axis=0) * self.force_scale
                if not np.all(np.isfinite(fmean)):
                    self.check_health()
                    raise InstabilityError(
                        f"the force on the cylinder became non-finite at t = "
                        f"{self.k * cfg.out_interval:.2f} D/U; the last good checkpoint is kept "
                        f"at {self.ckpt} (if any); rerun with a finer --resolution or a lower "
                        "--mach")
                self.diag_t.append((self.k - 0.5) * cfg.out_interval)
                self.diag_f.append(fmean)
                if self.k >= cfg.n_spinup:
                    self._record_snapshot()
                if self.k % health_every == 0:
                    self.check_health()
                now = time.monotonic()
                if bar is not None and now - tick_t > (1.0 if sys.stderr.isatty() else 30.0):
                    mlups = (self.k - tick_k) * spo * cells / (now - tick_t) / 1e6
                    tick_t, tick_k = now, self.k
                    st = running_strouhal(np.asarray(self.diag_t),
                                          np.asarray(self.diag_f)[:, 1])
                    bar.set_postfix_str(f"MLUPS={mlups:.1f} St={st:.4f} "
                                        f"Cd={fmean[0]:.3f} Cl={fmean[1]:+.3f}", refresh=False)
                if bar is not None:
                    bar.update(round(cfg.out_interval, 6))
                if now - last_ckpt > self.checkpoint_every:
                    self.save_checkpoint()
                    last_ckpt = time.monotonic()
            self.save_checkpoint()
        except KeyboardInterrupt:
            if bar is not None:
                bar.close()
                bar = None
            print(f"interrupted at t = {self.k * cfg.out_interval:.2f} D/U; saving a checkpoint "
                  f"in {self.wdir} (continue with --resume)", file=sys.stderr)
            self.save_checkpoint()
            raise
        finally:
            if bar is not None:
                bar.close()
        wall = time.monotonic() - start_t
        mean_mlups = (self.k - start_k) * spo * cells / wall / 1e6 if wall > 0 else float("nan")
        return {"mlups": mean_mlups, "complete": self.k >= total}

    def _record_snapshot(self) -> None:
        self.solver._macro(self.solver.f[self.solver.cur])
        snap = self.sampler.sample()
        if not np.all(np.isfinite(snap)):
            self.check_health()
            raise InstabilityError(f"non-finite velocity in snapshot {self.n_rec}; the last "
                                   f"good checkpoint is kept at {self.ckpt}")
        self.rec["velocity"][self.n_rec] = snap.astype(self.cfg.dtype)
        self.n_rec += 1

    # ------------------------------------------------------------------ output
    def solid_on_output(self) -> np.ndarray:
        X, Y = np.meshgrid(self.axes[0], self.axes[1], indexing="ij")
        s = (X ** 2 + Y ** 2 < 0.25).astype(np.uint8)
        if self.cfg.dim == 3:
            s = np.repeat(s[:, :, None], len(self.axes[2]), axis=2)
        return s

    def write_output(self) -> dict:
        cfg = self.cfg
        # snapshot k is recorded after n_spinup + k output intervals (spinup rounded to one)
        t = cfg.out_interval * (cfg.n_spinup + np.arange(cfg.n_record))
        diag_t = np.asarray(self.diag_t)
        f = np.asarray(self.diag_f).reshape(-1, cfg.dim)
        diagnostics = {"time": diag_t, "cd": f[:, 0], "cl": f[:, 1]}
        if cfg.dim == 3:
            diagnostics["cl_z"] = f[:, 2]
        stats = force_diagnostics(diag_t, f[:, 0], f[:, 1], t_start=cfg.spinup)
        if cfg.dim == 3:
            stats.update(self._spanwise_diagnostics())
        attrs = {f"measured_{k}": float(v) for k, v in stats.items()}
        attrs.update(resolution=cfg.resolution, tau=cfg.tau, u_lattice=cfg.u_lattice,
                     generate_config=cfg.to_json())
        header = Wake(x=self.axes[0], y=self.axes[1], z=self.axes[2] if cfg.dim == 3 else None,
                      t=t, velocity=np.zeros((0,), np.float32), reynolds=cfg.reynolds,
                      time_periodic=False, span_periodic=cfg.dim == 3,
                      source=_source_text(cfg, self.arch), solid=self.solid_on_output(),
                      diagnostics=diagnostics, attrs=attrs)
        ds = self.rec["velocity"]
        with WakeWriter(self.out, header, cfg.n_record, dtype=np.dtype(cfg.dtype)) as w:
            for i in range(cfg.n_record):
                w.append(np.asarray(ds[i]))
        self.rec.close()
        self.rec = None
        return stats

    def _spanwise_diagnostics(self, n_snapshots: int = 40) -> dict:
        x, y, z = self.axes
        ds = self.rec["velocity"]
        return near_wake_spanwise(lambda i, sx, sy: ds[i, sx, sy], x, y, z, self.cfg.n_record,
                                  max_snapshots=n_snapshots)

    def close(self) -> None:
        if self.rec is not None:
            self.rec.close()
            self.rec = None


def generate(cfg: GenerateConfig, out: str | os.PathLike, resume: bool = False,
             progress: bool = True, checkpoint_every: float = 180.0,
             keep_work: bool = False, stop_at: int | None = None) -> dict:
    """Run the solver for ``cfg`` and write the wake file ``out`` atomically.

    Parameters
    ----------
    resume : continue from ``<out>.work/checkpoint.npz`` when it exists (same config).
    checkpoint_every : wall-clock seconds between checkpoints.
    keep_work : keep the checkpoint and partial record after success.
    stop_at : stop (with a checkpoint, no output) after this many output intervals.

    Returns
    -------
    dict with the measured force statistics (st, cd_mean, cl_amplitude, cl_rms, ...), the
    wall time in seconds and the output path.
    """
    cfg.validate()
    from . import device

    device.check_lbm(cfg)  # before the lock file and the checkpoint folder
    out = Path(out)
    t0 = time.monotonic()
    lock = _lock_output(out)
    try:
        return _generate_locked(cfg, out, resume, progress, checkpoint_every, keep_work,
                                stop_at, t0)
    finally:
        lock.close()


def _lock_output(out: Path):
    """An exclusive lock on <out>.lock: two processes never share one checkpoint."""
    import fcntl

    out.parent.mkdir(parents=True, exist_ok=True)
    f = open(out.with_name(out.name + ".lock"), "w")  # noqa: SIM115 - held until done
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise ValueError(f"another process is generating {out}; wait for it to finish "
                         "(it writes the file atomically)") from None
    return f


def _generate_locked(cfg, out, resume, progress, checkpoint_every, keep_work, stop_at, t0):
    run = _Run(cfg, out, checkpoint_every, progress)
    try:
        resumed = resume and run.load_checkpoint()
        if not resumed:
            run.start_fresh()
        elif progress:
            print(f"resuming from {run.ckpt} at t = {run.k * cfg.out_interval:.2f} D/U",
                  file=sys.stderr)
        run.warm_up()
        info = run.run(stop_at=stop_at)
        if not info["complete"]:
            return {**info, "wall_seconds": time.monotonic() - t0, "path": None}
        stats = run.write_output()
    finally:
        run.close()
    if not keep_work:
        shutil.rmtree(run.wdir, ignore_errors=True)
    stats.update(info, wall_seconds=time.monotonic() - t0, path=str(out))
    return stats


# ------------------------------------------------------------------------- CLI
def add_generate_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``taichinav wake generate``."""
    p = parser
    p.add_argument("--dim", type=int, choices=(2, 3), required=True,
                   help="2 (a plane) or 3 (a periodic span)")
    p.add_argument("--re", type=float, default=300.0, help="Reynolds number (default 300)")
    p.add_argument("--resolution", type=int, default=None, metavar="CELLS_PER_D",
                   help="lattice cells per diameter (default 20 in 2D, 12 in 3D)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="output wake file (default: the cache, "
                   "data/wakes/cylinder<dim>d_re<re>.h5)")
    p.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint in <out>.work/ if there is one")
    p.add_argument("--arch", default="auto", choices=("auto", "cpu", "cuda", "vulkan"),
                   help="where the solver runs: auto takes CUDA, then a Vulkan GPU, then the "
                   "CPU, never a software Vulkan driver such as lavapipe (default auto)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    p.add_argument("--mach", type=float, default=None,
                   help="largest lattice Mach number, which sets the lattice time step "
                   "(default 0.15)")
    p.add_argument("--spinup", type=float, default=None, help="simulated time before recording "
                   "starts, D/U (default 40 in 2D, 50 in 3D)")
    p.add_argument("--record", type=float, default=None, help="recorded window, D/U (60)")
    p.add_argument("--out-interval", type=float, default=None, help="time between "
                   "snapshots, D/U (default 0.05)")
    p.add_argument("--out-spacing", type=float, default=None,
                   help="output grid spacing, D (0.05 in 2D, 0.1 in 3D)")
    p.add_argument("--region", type=float, nargs=4, default=None,
                   metavar=("X0", "X1", "Y0", "Y1"),
                   help="region written to the file, D (default -2 12 -4 4; in 3D "
                   "over the whole span)")
    p.add_argument("--domain", type=float, nargs=3, default=None,
                   metavar=("XMIN", "XMAX", "YHALF"),
                   help="lattice extent, D: x in [XMIN, XMAX], y in [-YHALF, YHALF] (default "
                   "-10 20 12 in 2D, -10 17 10 in 3D)")
    p.add_argument("--span", type=float, default=None, help="3D spanwise period, D (4)")
    p.add_argument("--collision", default=None, choices=("rr", "bgk"),
                   help="collision model: rr, recursive regularized (default; stable with "
                   "tau close to 0.5, so at coarse resolution), or bgk, single relaxation time")
    p.add_argument("--dtype", default=None, choices=("float32", "float16"),
                   help="stored velocity precision (default float32 in 2D, float16 in 3D, "
                   "which halves the file)")
    p.add_argument("--seed", type=int, default=None, help="seed of the 3D perturbation")
    p.add_argument("--checkpoint-every", type=float, default=180.0,
                   help="seconds between checkpoints (180)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--estimate", action="store_true",
                   help="print what the run would cost (lattice, memory, file size, and the "
                   "wall time from a few steps timed here), write nothing and exit")


def config_from_args(args) -> GenerateConfig:
    over = {"resolution": args.resolution, "mach": args.mach, "spinup": args.spinup,
                "record": args.record, "out_interval": args.out_interval,
                "out_spacing": args.out_spacing, "span": args.span, "collision": args.collision,
                "dtype": args.dtype, "seed": args.seed}
    if args.region is not None:
        over["region"] = tuple(args.region)
    if args.domain is not None:
        over["x_min"], over["x_max"], over["y_half"] = args.domain
    cfg = default_config(args.dim, args.re, **over)
    cfg.validate()
    return cfg


def run_generate(args) -> int:
    """Entry point of ``taichinav wake generate``; returns the exit code."""
    from . import runtime

    cfg = config_from_args(args)
    out = Path(args.out) if args.out is not None else output_path(cfg)
    if args.resume and out.exists() and not work_dir(out).exists():
        print(f"{out} is already complete; nothing to resume")
        return 0
    if not args.resume and not args.estimate:
        # hours of a 3D run (or a wake that results files name by hash) are not thrown away
        # by a repeated command
        if checkpoint_path(out).exists():
            raise ValueError(f"{work_dir(out)} holds an unfinished run of {out}; pass --resume "
                             "to continue it or delete that folder to start over")
        if out.exists():
            raise ValueError(f"{out} already exists; delete it to generate it again, or "
                             "choose --out")
    arch = runtime.init(arch=args.arch, threads=args.threads)
    if args.estimate:
        est = estimate(cfg)
        print(format_estimate(cfg, est))
        print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                          for k, v in est.items()}))
        return 0
    print(f"generating {out}: {cfg.dim}D Re={cfg.reynolds:g}, {cfg.resolution} cells/D, "
          f"lattice {'x'.join(map(str, cfg.shape))} = {cfg.cells / 1e6:.2f} M cells, tau "
          f"{cfg.tau:.4f}, u_lattice {cfg.u_lattice:.4f}, {cfg.steps_per_output} steps per "
          f"snapshot, {cfg.n_record} snapshots, arch {arch}", file=sys.stderr)
    try:
        stats = generate(cfg, out, resume=args.resume, progress=not args.no_progress,
                         checkpoint_every=args.checkpoint_every)
    except InstabilityError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({k: (round(v, 5) if isinstance(v, float) else v)
                      for k, v in stats.items()}))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m taichinav.wakegen",
                                     description="Generate a cylinder wake file (LBM).")
    add_generate_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_generate(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
