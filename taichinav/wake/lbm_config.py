"""Wake generation's configuration: what defines a generated wake and the lattice numbers
derived from it (time step, relaxation time, lattice shape), the default settings per
dimension, and what a run costs.

Units: lengths in D, velocities in U, time in D/U. The lattice has ``resolution`` cells per D
and an inlet speed ``u_lattice = out_interval * resolution / steps_per_output`` chosen so that
an output interval is a whole number of steps and Ma = u_lattice / c_s <= ``mach``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

CS = 1.0 / math.sqrt(3.0)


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
    streaming : "pull" (two population buffers, the 2D default) or "aa" (one, streamed in
        place: the 3D default)
    storage : "f32" or "f16s" (float16 populations, with streaming "aa"): kernels.lbm.storage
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
    streaming: str = "pull"
    storage: str = "f32"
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
        from ..kernels.lbm.inplace import Streaming
        from ..kernels.lbm.storage import Storage

        if (Streaming.parse(self.streaming) is Streaming.PULL
                and Storage.parse(self.storage) is not Storage.F32):
            raise ValueError(f"--storage {self.storage} needs --streaming aa")

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> GenerateConfig:
        d = json.loads(text)
        d["region"] = tuple(d["region"])
        return cls(**d)


# settings that say what is recorded or how the populations are stored, not which flow: a
# developed state (the checkpoint of one run) can start another that differs only in these
RECORDING_FIELDS = frozenset({"spinup", "record", "out_spacing", "region", "dtype", "seed",
                              "perturbation", "streaming", "storage"})


def flow_differences(a: GenerateConfig, b: GenerateConfig) -> list[str]:
    """The settings outside RECORDING_FIELDS in which a and b differ."""
    return [f.name for f in dataclasses.fields(a) if f.name not in RECORDING_FIELDS
            and getattr(a, f.name) != getattr(b, f.name)]


SETTLED_SPINUP_FINE = 110.0  # 3D spin-up from 20 cells/D up, D/U (docs/wake.md)


def default_config(dim: int, re: float = 300.0, **overrides) -> GenerateConfig:
    """Default configuration for a dimension (docs/wake.md gives the measured accuracy).

    2D: 20 cells per D, lattice x in [-10, 20], y in [-12, 12] (blockage 4.2%), 40 D/U of
    spin-up, 60 D/U recorded, output 0.05 D every 0.05 D/U, float32.
    3D: 12 cells per D, x in [-10, 17], y in [-10, 10] (blockage 5%), span 4 D, 50 D/U of
    spin-up (SETTLED_SPINUP_FINE from 20 cells/D), 60 D/U recorded, output 0.1 D every
    0.05 D/U, float16 (about 3 GB); the in-place (AA) step in float32, which gives the
    two-buffer step's wake to the digits `wake info` prints at twice its rate on a CPU
    (docs/wake.md).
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
                "out_spacing": 0.1, "dtype": "float16", "streaming": "aa"}
    else:
        raise ValueError(f"--dim must be 2 or 3, got {dim}")
    base.update({k: v for k, v in overrides.items() if v is not None})
    if dim == 3 and overrides.get("spinup") is None and base["resolution"] >= 20:
        # the finer lattice seeds the spanwise instability later: at 20 cells/D the wake
        # turns three-dimensional only at t = 70 D/U, and its settled record starts at 110
        base["spinup"] = SETTLED_SPINUP_FINE
    return GenerateConfig(**base)


def cost(cfg: GenerateConfig) -> dict:
    """What a run of ``cfg`` costs, from its configuration alone: lattice, steps, updates,
    memory of the populations and size of the output record."""
    q = 9 if cfg.dim == 2 else 19
    steps = (cfg.n_spinup + cfg.n_record - 1) * cfg.steps_per_output
    out_nodes = int(np.prod([len(a) for a in cfg.output_axes()]))
    return {"lattice": list(cfg.shape), "cells": cfg.cells, "steps": steps,
            "updates": steps * cfg.cells,
            # two buffers of Q float32 per cell (pull), or one in place (aa) of f32 or f16s
            "population_bytes": (2 * q * 4 if cfg.streaming == "pull" else
                                 q * (2 if cfg.storage == "f16s" else 4)) * cfg.cells,
            "output_bytes": cfg.n_record * out_nodes * cfg.dim * np.dtype(cfg.dtype).itemsize,
            "simulated_time": cfg.spinup + cfg.record}
