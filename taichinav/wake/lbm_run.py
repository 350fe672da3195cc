"""The checkpointed run loop of wake generation: the solver stepped, snapshots recorded,
health checked, checkpoints written and resumed, and the wake file written at the end.

The run loop alone owns time, output cadence, checkpoints and health checks; the kernels
(``taichinav.kernels.lbm``) only step, sample and reduce.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from ..provenance import code_version
from .diagnostics import force_diagnostics, near_wake_spanwise
from .file import Wake, WakeWriter
from .lattice import _KERNEL_CACHE, _initial_velocity, _solver, check_state, load_state
from .lbm_config import CS, GenerateConfig
from .lbm_work import (
    _atomic_savez,
    _lock_output,
    checkpoint_path,
    sigterm_as_interrupt,
    work_dir,
)

CHECKPOINT_VERSION = 1


class InstabilityError(RuntimeError):
    """The solver produced non-finite values or runaway velocities."""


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


# ------------------------------------------------------------------------ run
class _Run:
    """One generation run; holds the solver, the partial record and the force history."""

    def __init__(self, cfg: GenerateConfig, out: Path, checkpoint_every: float, progress: bool):
        import h5py

        from ..backend import runtime
        from ..kernels.lbm.sample import GridSampler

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
        self.initial_state: dict = {}  # where a run that starts from a state began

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

    def start_fresh(self, initial_state=None) -> None:
        """A uniform stream (perturbed in 3D), or the populations of another run's
        checkpoint of the same flow (initial_state): its developed wake, recorded anew."""
        if initial_state is None:
            self.solver.initialize(_initial_velocity(self.cfg))
        else:
            self.initial_state = load_state(self.solver, self.cfg, initial_state)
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
            if "initial_state" in z:
                self.initial_state = json.loads(str(z["initial_state"]))
        self._open_record(fresh=False)
        return True

    def save_checkpoint(self) -> None:
        self.check_health()
        self.rec.flush()
        _atomic_savez(self.ckpt, version=np.int64(CHECKPOINT_VERSION),
                      config=np.array(self.cfg.to_json()), f=self.solver.populations(),
                      steps=np.int64(self.solver.steps_done), k=np.int64(self.k),
                      n_rec=np.int64(self.n_rec), diag_t=np.asarray(self.diag_t, np.float64),
                      diag_f=np.asarray(self.diag_f, np.float64).reshape(-1, self.cfg.dim),
                      initial_state=np.array(json.dumps(self.initial_state)))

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
                     generate_config=cfg.to_json(), **self.initial_state)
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
             keep_work: bool = False, stop_at: int | None = None,
             initial_state: str | os.PathLike | None = None) -> dict:
    """Run the solver for ``cfg`` and write the wake file ``out`` atomically.

    Parameters
    ----------
    resume : continue from ``<out>.work/checkpoint.npz`` when it exists (same config).
    checkpoint_every : wall-clock seconds between checkpoints.
    keep_work : keep the checkpoint (the last state) and the record after success.
    initial_state : start a fresh run from this checkpoint of a run of the same flow (what
        RECORDING_FIELDS leave out must match) instead of a uniform stream; t = 0 of the
        new run is that state (its time in the old run is stored as initial_state_time).
    stop_at : stop (with a checkpoint, no output) after this many output intervals.

    Returns
    -------
    dict with the measured force statistics (st, cd_mean, cl_amplitude, cl_rms, ...), the
    wall time in seconds and the output path.
    """
    cfg.validate()
    from ..backend import device

    device.check_lbm(cfg)  # before the lock file and the checkpoint folder
    if initial_state is not None:
        check_state(cfg, initial_state)
    out = Path(out)
    t0 = time.monotonic()
    lock = _lock_output(out)
    try:
        return _generate_locked(cfg, out, resume, progress, checkpoint_every, keep_work,
                                stop_at, t0, initial_state)
    finally:
        lock.close()


def _generate_locked(cfg, out, resume, progress, checkpoint_every, keep_work, stop_at, t0,
                     initial_state=None):
    run = _Run(cfg, out, checkpoint_every, progress)
    try:
        resumed = resume and run.load_checkpoint()
        if not resumed:
            run.start_fresh(initial_state)
        elif progress:
            print(f"resuming from {run.ckpt} at t = {run.k * cfg.out_interval:.2f} D/U",
                  file=sys.stderr)
        run.warm_up()
        with sigterm_as_interrupt():  # a kill saves a checkpoint, as Ctrl-C does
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
