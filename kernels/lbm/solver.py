"""The lattice-Boltzmann stepper: fused pull-streaming + collision on one cell per thread.

:class:`SolverConfig` fixes everything that shapes the compiled code (lattice, collision,
boundary kinds, grid size); :class:`LBMSolver` builds the fields and kernels once for it.
Buffers always hold post-collision populations; one step gathers them from the neighbours
(applying the boundary rules where a link leaves the fluid), collides and writes the other
buffer. Lattice units throughout (cell 1, step 1, rho0 = 1).

Boundaries
----------
x : ``"inflow"`` (column 0 is an equilibrium velocity inlet at the density of its neighbour;
    the last column extrapolates the incoming populations, zero gradient, behind a sponge of
    rising viscosity) or ``"periodic"``.
y : ``"slip"`` (specular reflection, half-way), ``"noslip"`` (half-way bounce-back) or
    ``"periodic"``.
z : periodic (3D).
Cylinder (optional): axis along z, Bouzidi interpolated bounce-back, force by momentum exchange.
"""


import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

from ..chunked import max_bytes as device_max_bytes
from .boundary import bouzidi, circle_link_fraction
from .collision import Collision, make_collision
from .equilibrium import make_equilibrium, make_moments
from .geometry import EDGE, FLUID, INLET, SOLID, cell_flags
from .host import SolverHost
from .inplace import Streaming
from .lattice import get_lattice
from .layers import make_absorb_rate, make_omega
from .populations import Populations, direction_groups
from .storage import Storage

__all__ = ["EDGE", "FLUID", "INLET", "SOLID", "LBMSolver", "SolverConfig", "lattice_bytes",
           "make_solver"]
X_KINDS = ("inflow", "periodic")
Y_KINDS = ("slip", "noslip", "periodic")


@dataclass(frozen=True)
class SolverConfig:
    """Compile-time configuration (lattice units unless said otherwise).

    shape : (nx, ny) or (nx, ny, nz) cells.
    lattice : "D2Q9" or "D3Q19".
    collision : "rr" or "bgk".
    x_boundary, y_boundary : see module docstring.
    cylinder : (cx, cy, radius) in lattice coordinates (node i sits at i), or None.
    sponge_start : first column of the outlet sponge (inflow only); -1 for none. In the sponge
        the viscosity rises to tau_sponge and the populations relax towards the free-stream
        equilibrium at rate ``absorb`` * s^2 (s: 0 -> 1 across the layer), which absorbs
        vortices and sound and fixes the pressure level.
    inlet_layer, lateral_layer : widths (cells) of the same absorbing layer after the inlet and
        along the lateral boundaries (0: none).
    absorb : peak relaxation rate per step of the absorbing layers.
    body_force : constant force density (d,) driving the flow (e.g. a Poiseuille channel).
    force_batch : most steps one :meth:`LBMSolver.advance` call may run.
    streaming : "pull" (two buffers, fused pull-stream + collide: :class:`LBMSolver`, the
        default) or "aa" (one buffer, in place: :class:`.inplace.InPlaceSolver`).
    storage : "f32" or "f16s" (float16 of (f_i - w_i) * 2^15, in-place streaming only:
        :mod:`.storage`). :func:`make_solver` builds the solver a config names.
    """

    shape: tuple
    lattice: str = "D2Q9"
    collision: str = "rr"
    x_boundary: str = "inflow"
    y_boundary: str = "slip"
    cylinder: "tuple | None" = None
    sponge_start: int = -1
    body_force: "tuple | None" = None
    force_batch: int = 64
    inlet_layer: int = 0
    lateral_layer: int = 0
    absorb: float = 0.0
    streaming: str = "pull"
    storage: str = "f32"

    def __post_init__(self):
        lat = get_lattice(self.lattice)
        if len(self.shape) != lat.d:
            raise ValueError(f"shape {self.shape} does not match lattice {lat.name}")
        if self.x_boundary not in X_KINDS:
            raise ValueError(f"unknown x boundary {self.x_boundary!r}; choose one of {X_KINDS}")
        if self.y_boundary not in Y_KINDS:
            raise ValueError(f"unknown y boundary {self.y_boundary!r}; choose one of {Y_KINDS}")
        Collision.parse(self.collision)
        streaming = Streaming.parse(self.streaming)
        storage = Storage.parse(self.storage)
        if streaming is Streaming.PULL and storage is not Storage.F32:
            raise ValueError(f"storage {storage.value!r} needs in-place streaming "
                             "(streaming='aa'); the two-buffer pull step stores float32")


def make_solver(cfg: SolverConfig, max_buffer: "int | None | str" = "device", lanes="auto"):
    """The solver of a config: :class:`LBMSolver` for streaming "pull", else
    :class:`.inplace.InPlaceSolver` (the same interface; lanes: its cells per thread along z,
    see :mod:`.lanes`)."""
    if Streaming.parse(cfg.streaming) is Streaming.PULL:
        return LBMSolver(cfg, max_buffer=max_buffer)
    from .inplace import InPlaceSolver

    return InPlaceSolver(cfg, max_buffer=max_buffer, lanes=lanes)


def lattice_bytes(shape, q: int, d: int) -> int:
    """Bytes of the solver's lattice fields in one buffer: two population copies, the
    velocity and the cell flags."""
    return math.prod(shape) * (2 * q * 4 + d * 4 + 1)


@ti.data_oriented
class LBMSolver(SolverHost):
    """Fields and compiled kernels for one :class:`SolverConfig`.

    Runtime parameters (no recompilation): ``tau`` (bulk relaxation time), ``tau_sponge``
    (at the outlet end of the sponge), ``u_inlet`` (lattice inlet velocity along +x).

    max_buffer : bytes one device buffer may hold (default: the device's, from
        ``kernels.chunked``; None on the CPU and CUDA). A lattice whose fields pass it keeps
        each population copy split by direction into buffers under it, and the velocity in a
        buffer of its own (:mod:`.populations`); the arithmetic is the same.
    """

    def __init__(self, cfg: SolverConfig, max_buffer: "int | None | str" = "device"):
        if Streaming.parse(cfg.streaming) is not Streaming.PULL:
            raise ValueError(f"LBMSolver streams with two buffers ('pull'), not "
                             f"{cfg.streaming!r}: build the solver with make_solver(cfg)")
        self.cfg = cfg
        lat = self.lat = get_lattice(cfg.lattice)
        self.d, self.q = lat.d, lat.q
        self._c, self._opp, self._mir = lat.c, lat.opp, lat.mirror(1)
        self._has_cyl = cfg.cylinder is not None
        self._has_force = cfg.body_force is not None
        self._sponge = cfg.x_boundary == "inflow" and cfg.sponge_start >= 0
        self._xper = cfg.x_boundary == "periodic"
        self._yper = cfg.y_boundary == "periodic"
        self._inflow = cfg.x_boundary == "inflow"
        self._slip = cfg.y_boundary == "slip"
        self._absorb = self._inflow and cfg.absorb > 0 and (
            cfg.sponge_start >= 0 or cfg.inlet_layer > 0 or cfg.lateral_layer > 0)
        self.shape = tuple(int(s) for s in cfg.shape)
        limit = device_max_bytes() if max_buffer == "device" else max_buffer
        split = limit is not None and lattice_bytes(self.shape, self.q, self.d) > limit
        groups = direction_groups(self.q, math.prod(self.shape), limit) if split else None
        self.f = [Populations(self.shape, self.q, groups) for _ in range(2)]
        self.flag = ti.field(ti.u8, shape=self.shape)
        if split:
            self.vel = ti.Vector.field(self.d, ti.f32)
            fb = ti.FieldsBuilder()
            fb.dense(ti.ijk if self.d == 3 else ti.ij, self.shape).place(self.vel)
            fb.finalize()
        else:
            self.vel = ti.Vector.field(self.d, ti.f32, shape=self.shape)
        self.force_hist = ti.Vector.field(self.d, ti.f32, shape=max(int(cfg.force_batch), 1))
        self.stats = ti.field(ti.f32, shape=3)  # n_bad, max |u|, total mass
        self.params = ti.field(ti.f32, shape=3)  # omega, omega_sponge, u_inlet
        self.cur = 0
        self.steps_done = 0
        self._collide = make_collision(lat, cfg.collision)
        self._equilibrium = make_equilibrium(lat)
        self._moments = make_moments(lat)
        self._omega = make_omega(cfg, self.shape, self._sponge)
        self._absorb_rate = make_absorb_rate(cfg, self.shape)
        self.set_params(tau=0.6, u_inlet=0.0)
        self._build_flags()

    # ----------------------------------------------------------------- host API
    def _build_flags(self) -> None:
        flag, self.solid2d = cell_flags(self.cfg, self.lat, self.shape)
        self.flag.from_numpy(flag)

    def initialize(self, velocity: np.ndarray, density: np.ndarray | None = None) -> None:
        """Set equilibrium populations from (nx, ny[, nz], d) velocity (lattice units)."""
        v = np.ascontiguousarray(velocity, dtype=np.float32)
        if v.shape != (*self.shape, self.d):
            raise ValueError(f"velocity has shape {v.shape}, expected {(*self.shape, self.d)}")
        self.vel.from_numpy(v)
        rho = np.ones(self.shape, dtype=np.float32) if density is None else density
        if getattr(self, "_rho_tmp", None) is None:
            self._rho_tmp = ti.field(ti.f32, shape=self.shape)
        self._rho_tmp.from_numpy(np.ascontiguousarray(rho, dtype=np.float32))
        self._init_eq(self.f[0], self._rho_tmp)
        self._init_eq(self.f[1], self._rho_tmp)
        self.cur = 0
        self.steps_done = 0

    def advance(self, nsteps: int) -> np.ndarray:
        """Run nsteps (<= force_batch); return the force on the body per step, (nsteps, d)."""
        if nsteps > self.force_hist.shape[0]:
            raise ValueError(f"advance({nsteps}) exceeds force_batch={self.force_hist.shape[0]}")
        self.force_hist.fill(0.0)
        for s in range(nsteps):
            self._step(self.f[self.cur], self.f[1 - self.cur], s)
            self.cur = 1 - self.cur
        self.steps_done += nsteps
        return self.force_hist.to_numpy()[:nsteps].astype(np.float64)

    def velocity(self) -> np.ndarray:
        """(nx, ny[, nz], d) float32 velocity, zero inside the body, lattice units."""
        self._macro(self.f[self.cur])
        return self.vel.to_numpy()

    def populations(self) -> np.ndarray:
        """(nx, ny[, nz], q) float32 post-collision populations (for checkpoints)."""
        return self.f[self.cur].to_numpy()

    def load_populations(self, f: np.ndarray, steps_done: int = 0) -> None:
        f = np.ascontiguousarray(f, dtype=np.float32)
        if f.shape != (*self.shape, self.q):
            raise ValueError(f"populations have shape {f.shape}, expected {(*self.shape, self.q)}")
        self.f[0].from_numpy(f)
        self.f[1].from_numpy(f)
        self.cur = 0
        self.steps_done = int(steps_done)

    def health(self) -> tuple[int, float, float]:
        """(number of non-finite or negative-density cells, max |u|, total mass)."""
        self._health(self.f[self.cur])
        s = self.stats.to_numpy()
        return int(s[0]), float(s[1]), float(s[2])

    # ------------------------------------------------------------------ kernels
    @ti.func
    def _wrap(self, s):
        """Periodic wrap of a neighbour index on the periodic axes."""
        if ti.static(self.d == 3):
            if s[2] < 0:
                s[2] += self.shape[2]
            elif s[2] >= self.shape[2]:
                s[2] -= self.shape[2]
        if ti.static(self._xper):
            if s[0] < 0:
                s[0] += self.shape[0]
            elif s[0] >= self.shape[0]:
                s[0] -= self.shape[0]
        if ti.static(self._yper):
            if s[1] < 0:
                s[1] += self.shape[1]
            elif s[1] >= self.shape[1]:
                s[1] -= self.shape[1]
        return s

    @ti.func
    def _gather_edge(self, src: ti.template(), I, slot):
        """Incoming populations at a boundary-adjacent fluid cell; adds the body force."""
        c, opp, mir = ti.static(self._c, self._opp, self._mir)
        nx, ny = ti.static(self.shape[0], self.shape[1])
        f = ti.Vector.zero(ti.f32, self.q)
        force = ti.Vector.zero(ti.f32, self.d)
        for q in ti.static(range(self.q)):
            cq = ti.Vector(ti.static(list(c[q])), dt=ti.i32)
            s = self._wrap(I - cq)
            if ti.static(self._inflow):
                s[0] = ti.min(ti.max(s[0], 0), nx - 1)  # outlet: zero-gradient extrapolation
            val = 0.0
            if s[1] < 0 or s[1] > ny - 1:
                if ti.static(self._slip):
                    s[1] = I[1]
                    val = src.get(s, mir[q])
                else:
                    val = src.get(I, opp[q])
            elif self.flag[s] == SOLID:
                if ti.static(self._has_cyl and (c[q][0] != 0 or c[q][1] != 0)):
                    cx, cy, r = ti.static(self.cfg.cylinder)
                    frac = circle_link_fraction(ti.cast(I[0], ti.f32) - cx,
                                                ti.cast(I[1], ti.f32) - cy,
                                                ti.static(float(-c[q][0])),
                                                ti.static(float(-c[q][1])), r)
                    nb = self._wrap(I + cq)
                    has_next = 0
                    f_next = 0.0
                    if self.flag[nb] != SOLID:
                        has_next = 1
                        f_next = src.get(nb, opp[q])
                    f_out = src.get(I, opp[q])
                    val = bouzidi(frac, f_out, f_next, src.get(I, q), has_next)
                    for a in ti.static(range(self.d)):
                        if ti.static(c[q][a] != 0):
                            force[a] += ti.static(float(-c[q][a])) * (f_out + val)
            else:
                val = src.get(s, q)
            f[q] = val
        if ti.static(self._has_cyl):
            self.force_hist[slot] += force
        return f

    @ti.kernel
    def _step(self, src: ti.template(), dst: ti.template(), slot: ti.i32):
        c = ti.static(self._c)
        for I in ti.grouped(self.flag):
            fl = self.flag[I]
            if fl == SOLID:
                dst.store(I, src.load(I))
            elif fl == INLET:
                ex = ti.Vector.unit(self.d, 0, dt=ti.i32)
                rho_n = src.load(I + ex).sum()
                u = ti.Vector.zero(ti.f32, self.d)
                u[0] = self.params[2]
                dst.store(I, self._equilibrium(rho_n, u))
            else:
                f = ti.Vector.zero(ti.f32, self.q)
                if fl == FLUID:
                    for q in ti.static(range(self.q)):
                        cq = ti.Vector(ti.static(list(c[q])), dt=ti.i32)
                        f[q] = src.get(self._wrap(I - cq), q)
                else:
                    f = self._gather_edge(src, I, slot)
                fpost, rho, u = self._collide(f, self._omega(I, self.params))
                if ti.static(self._absorb):
                    sig = self._absorb_rate(I)
                    if sig > 0.0:
                        u_ff = ti.Vector.zero(ti.f32, self.d)
                        u_ff[0] = self.params[2]
                        fpost += sig * (self._equilibrium(1.0, u_ff) - fpost)
                if ti.static(self._has_force):
                    g = ti.Vector(ti.static(list(self.cfg.body_force)), dt=ti.f32)
                    fpost += self._equilibrium(rho, u + g / rho) - self._equilibrium(rho, u)
                dst.store(I, fpost)

    @ti.kernel
    def _init_eq(self, dst: ti.template(), rho: ti.template()):
        for I in ti.grouped(self.flag):
            dst.store(I, self._equilibrium(rho[I], self.vel[I]))

    @ti.kernel
    def _macro(self, src: ti.template()):
        for I in ti.grouped(self.flag):
            u = ti.Vector.zero(ti.f32, self.d)
            if self.flag[I] != SOLID:
                u = self._velocity(src.load(I))
            self.vel[I] = u

    @ti.kernel
    def _health(self, src: ti.template()):
        self.stats[0] = 0.0
        self.stats[1] = 0.0
        self.stats[2] = 0.0
        for I in ti.grouped(self.flag):
            if self.flag[I] != SOLID:
                rho = src.load(I).sum()
                bad = not (rho > 0.0 and rho < 1e6)  # catches NaN too
                umax = 0.0
                if not bad:
                    _, u, _ = self._moments(src.load(I))
                    umax = u.norm()
                    bad = not (umax < 1e3)
                if bad:
                    self.stats[0] += 1.0
                else:
                    ti.atomic_max(self.stats[1], umax)
                    self.stats[2] += rho
