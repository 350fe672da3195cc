"""In-place streaming on one population copy: the AA pattern (Bailey et al. 2009).

The two-buffer pull step (:mod:`.solver`) reads every cell's incoming populations from the
neighbours' copy and writes a second copy. Here one copy A is updated in place, alternating two
steps, so that every slot a cell writes is one that only it reads in the same step:

* from the *standard* phase (0), where A[x][i] = f*_i(x), the post-collision populations (the
  layout of the two-buffer solver): the **neighbour step** pulls f_i(x) = A[x - c_i][i],
  collides, and pushes g_i(x) to A[x + c_i][opp i] (where it arrives, reversed). Phase 1.
* from the *swapped* phase (1), where A[x][opp i] holds the population arriving at x along
  c_i: the **local step** reads A[x][opp i], collides and writes A[x][i]. Phase 0 again.

Half the memory of two copies and no write-allocate traffic: every slot written was read by
the same thread just before. The collision takes its moments and rebuilds the populations by
pairs of opposite directions (``make_collision(..., by_pairs=True)``): the same operator.

Boundaries behave exactly as in the two-buffer step (the same rules on the same post-collision
values): the rules that read a population a cell would not pull (Bouzidi's f*_opp and f*_q at
the wall-adjacent cell, the slip walls' mirrored neighbour, the outlet's extrapolation, no-slip
bounce-back) read it from a small side copy P of the post-collision populations of the
boundary cells (EDGE and INLET, z-invariant sets), written every step, double-buffered; the
inlet's density of its neighbour comes from a double-buffered column. A cell pushes no
population into a solid cell or off a non-periodic side: those leave through P. So no read
races with a write, in either phase, and the populations after a step equal the two-buffer
solver's to float32 rounding (the summation order of the paired collision).

Host copies (``populations``, checkpoints) are always in the standard layout, whatever the
phase; loading one restarts in phase 0.
"""

import enum
import math

import numpy as np
import taichi as ti

from ..chunked import max_bytes as device_max_bytes
from .boundary import bouzidi, circle_link_fraction
from .collision import make_collision
from .equilibrium import make_equilibrium, make_moments_pairs
from .geometry import EDGE, FLUID, INLET, SOLID, cell_flags, wrapped
from .host import SolverHost
from .inplace_copies import InPlaceCopies
from .lanes import LanesStep
from .lattice import get_lattice
from .layers import make_absorb_rate, make_omega
from .populations import direction_groups
from .storage import Storage, Store


class Streaming(enum.Enum):
    PULL = "pull"  # two buffers, fused pull-stream + collide (solver.LBMSolver)
    AA = "aa"  # one buffer, in place, alternating neighbour and local steps (InPlaceSolver)

    @classmethod
    def parse(cls, name) -> "Streaming":
        if isinstance(name, Streaming):
            return name
        try:
            return cls(str(name).lower())
        except ValueError:
            raise ValueError(f"unknown streaming scheme {name!r}; choose one of "
                             f"{', '.join(m.value for m in cls)}") from None


def inplace_lattice_bytes(shape, q: int, d: int, storage="f32") -> int:
    """Bytes of the in-place solver's lattice fields in one buffer: one population copy, the
    velocity and the cell flags."""
    return math.prod(shape) * (q * Storage.parse(storage).bytes + d * 4 + 1)


LANES = 4  # cells per thread of the 3D lanes step on a CPU (8 compiled four times as long
#            for no clear gain in a trial)


def auto_lanes(shape, split: bool) -> int:
    """The lanes step's block on a CPU for a 3D lattice whose span divides by it; else 1.
    GPUs keep one cell per thread: their threads are the SIMD lanes."""
    arch = ti.lang.impl.current_cfg().arch
    cpu = arch in (ti.x64, ti.arm64)
    return LANES if cpu and len(shape) == 3 and not split and shape[2] % LANES == 0 else 1


@ti.data_oriented
class InPlaceSolver(SolverHost, LanesStep, InPlaceCopies):
    """:class:`.solver.LBMSolver`'s interface and physics on one in-place population copy.

    cfg.streaming must be "aa"; cfg.storage "f32" or "f16s". ``cur`` and ``f`` exist for
    callers written for the two-buffer solver: both entries of ``f`` are the one copy, and
    ``_macro``/``health`` read it in whichever phase it is.
    lanes : cells along z per thread in the interior fluid (:mod:`.lanes`); "auto" takes
        :func:`auto_lanes`, 1 the one-cell step everywhere. The same populations to float32
        rounding either way.
    """

    def __init__(self, cfg, max_buffer: "int | None | str" = "device", lanes="auto"):
        if Streaming.parse(cfg.streaming) is not Streaming.AA:
            raise ValueError(f"InPlaceSolver streams in place ('aa'), not {cfg.streaming!r}")
        self.cfg = cfg
        lat = self.lat = get_lattice(cfg.lattice)
        self.d, self.q = lat.d, lat.q
        self._c, self._opp, self._mir = lat.c, lat.opp, lat.mirror(1)
        self._nc = tuple(tuple(-x for x in v) for v in lat.c)  # -c_q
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
        self._per = (self._xper, self._yper, True)[:self.d]  # z (3D) is always periodic
        self.nz = self.shape[2] if self.d == 3 else 1
        self.storage = Storage.parse(cfg.storage)
        limit = device_max_bytes() if max_buffer == "device" else max_buffer
        cells = math.prod(self.shape)
        split = limit is not None and inplace_lattice_bytes(
            self.shape, self.q, self.d, self.storage) > limit
        groups = direction_groups(self.q, cells, limit) if split else None
        self.lanes = auto_lanes(self.shape, split) if lanes == "auto" else int(lanes)
        self.pop = Store(self.shape, lat.w, self.storage, groups, lanes=self.lanes,
                         cz=[v[-1] for v in lat.c])
        self.f = [self.pop, self.pop]
        self.cur = 0
        self.phase = 0
        self.flag = ti.field(ti.u8, shape=self.shape)
        if split:
            self.vel = ti.Vector.field(self.d, ti.f32)
            fb = ti.FieldsBuilder()
            fb.dense(ti.ijk if self.d == 3 else ti.ij, self.shape).place(self.vel)
            fb.finalize()
        else:
            self.vel = ti.Vector.field(self.d, ti.f32, shape=self.shape)
        flag, self.solid2d = cell_flags(cfg, lat, self.shape)
        foot = flag if self.d == 2 else flag[:, :, 0]
        side = (foot == EDGE) | (foot == INLET)
        sidx = np.full(foot.shape, -1, np.int32)
        sidx[side] = np.arange(int(side.sum()), dtype=np.int32)
        self.n_side = max(int(side.sum()) * self.nz, 1)
        self.sidx = ti.field(ti.i32, shape=foot.shape)
        self.side = ti.Vector.field(self.q, ti.f32, shape=(2, self.n_side))
        self.rho_in = ti.field(ti.f32, shape=(2, self.shape[1], self.nz))
        self.force_hist = ti.Vector.field(self.d, ti.f32, shape=max(int(cfg.force_batch), 1))
        self.stats = ti.field(ti.f32, shape=3)  # n_bad, max |u|, total mass
        self.params = ti.field(ti.f32, shape=3)  # omega, omega_sponge, u_inlet
        self.steps_done = 0
        self._collide = make_collision(lat, cfg.collision, by_pairs=True)
        self._equilibrium = make_equilibrium(lat, by_pairs=True)
        self._moments = make_moments_pairs(lat)
        self._omega = make_omega(cfg, self.shape, self._sponge)
        self._absorb_rate = make_absorb_rate(cfg, self.shape)
        self.flag.from_numpy(flag)
        self.sidx.from_numpy(sidx)
        self.set_params(tau=0.6, u_inlet=0.0)

    # ----------------------------------------------------------------- host API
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
        self._init_eq(self._rho_tmp)
        self._fill_side()
        self.phase = 0
        self.steps_done = 0

    def advance(self, nsteps: int) -> np.ndarray:
        """Run nsteps (<= force_batch); return the force on the body per step, (nsteps, d)."""
        if nsteps > self.force_hist.shape[0]:
            raise ValueError(f"advance({nsteps}) exceeds force_batch={self.force_hist.shape[0]}")
        self.force_hist.fill(0.0)
        for s in range(nsteps):
            if self.lanes > 1:
                self._step_lanes(self.phase)
            self._step(self.phase, s)
            if self.lanes > 1:
                self._write_side(self.phase)
            self.phase = 1 - self.phase
        self.steps_done += nsteps
        return self.force_hist.to_numpy()[:nsteps].astype(np.float64)

    # --------------------------------------------------------------- addressing
    @ti.func
    def _shift(self, I, dx: ti.template()):
        """I + dx (dx a static offset), wrapped on the periodic axes only."""
        s = I + ti.Vector(ti.static(list(dx)), dt=ti.i32)
        for a in ti.static(range(self.d)):
            if ti.static(self._per[a]):
                s[a] = wrapped(s[a], self.shape[a], dx[a])
        return s

    @ti.func
    def _inside(self, s):
        """Whether s (wrapped on the periodic axes) lies on the lattice."""
        ok = True
        for a in ti.static(range(self.d)):
            if ti.static(not self._per[a]):
                ok = ok and s[a] >= 0 and s[a] < self.shape[a]
        return ok

    @ti.func
    def _sid(self, I):
        """Index of boundary cell I in the side copy."""
        k = self.sidx[I[0], I[1]]
        if ti.static(self.d == 3):
            k = k * self.nz + I[2]
        return k

    @ti.func
    def _zi(self, I):
        z = 0
        if ti.static(self.d == 3):
            z = I[2]
        return z

    @ti.func
    def _incoming(self, I, q: ti.template(), ph: ti.template()):
        """The population arriving at I along c_q by plain streaming, f*_q(I - c_q)."""
        val = 0.0
        if ti.static(ph == 0):
            val = self.pop.get(self._shift(I, self._nc[q]), q)
        else:
            val = self.pop.get_sw(I, self._opp[q])
        return val

    # ------------------------------------------------------------------ kernels
    @ti.func
    def _gather_edge(self, I, slot, ph: ti.template()):
        """Incoming populations at a boundary-adjacent fluid cell (the two-buffer solver's
        rules on the same values); adds the body force."""
        c, opp, mir = ti.static(self._c, self._opp, self._mir)
        nx, ny = ti.static(self.shape[0], self.shape[1])
        own = self.side[ph, self._sid(I)]
        f = ti.Vector.zero(ti.f32, self.q)
        force = ti.Vector.zero(ti.f32, self.d)
        for q in ti.static(range(self.q)):
            s = self._shift(I, self._nc[q])
            clamped = False
            if ti.static(self._inflow):
                s0 = ti.min(ti.max(s[0], 0), nx - 1)  # outlet: zero-gradient extrapolation
                clamped = s0 != s[0]
                s[0] = s0
            val = 0.0
            if s[1] < 0 or s[1] > ny - 1:
                if ti.static(self._slip):
                    s[1] = I[1]
                    val = self.side[ph, self._sid(s)][mir[q]]  # s: on the wall row
                else:
                    val = own[opp[q]]
            elif self.flag[s] == SOLID:
                if ti.static(self._has_cyl and (c[q][0] != 0 or c[q][1] != 0)):
                    cx, cy, r = ti.static(self.cfg.cylinder)
                    frac = circle_link_fraction(ti.cast(I[0], ti.f32) - cx,
                                                ti.cast(I[1], ti.f32) - cy,
                                                ti.static(float(-c[q][0])),
                                                ti.static(float(-c[q][1])), r)
                    nb = self._shift(I, c[q])
                    has_next = 0
                    f_next = 0.0
                    if self.flag[nb] != SOLID:
                        has_next = 1
                        # f*_opp(nb) is what I pulls along opp: race-free in both phases
                        f_next = self._incoming(I, opp[q], ph)
                    f_out = own[opp[q]]
                    val = bouzidi(frac, f_out, f_next, own[q], has_next)
                    for a in ti.static(range(self.d)):
                        if ti.static(c[q][a] != 0):
                            force[a] += ti.static(float(-c[q][a])) * (f_out + val)
            elif clamped:
                val = self.side[ph, self._sid(s)][q]  # s: on the last column
            else:
                val = self._incoming(I, q, ph)
            f[q] = val
        if ti.static(self._has_cyl):
            self.force_hist[slot] += force
        return f

    @ti.kernel
    def _step(self, ph: ti.template(), slot: ti.i32):
        c, opp = ti.static(self._c, self._opp)
        nw = ti.static(1 - ph)
        for I in ti.grouped(self.flag):
            fl = self.flag[I]
            todo = fl != SOLID
            if ti.static(self.lanes > 1):
                todo = todo and fl != FLUID  # the lanes step did those
            if todo:
                g = ti.Vector.zero(ti.f32, self.q)
                if fl == INLET:
                    u = ti.Vector.zero(ti.f32, self.d)
                    u[0] = self.params[2]
                    g = self._equilibrium(self.rho_in[ph, I[1], self._zi(I)], u)
                else:
                    f = ti.Vector.zero(ti.f32, self.q)
                    if fl == FLUID:
                        if ti.static(ph == 1):
                            for q in ti.static(range(self.q)):
                                f[q] = self.pop.get_sw(I, opp[q])
                        else:
                            for q in ti.static(range(self.q)):
                                f[q] = self._incoming(I, q, ph)
                    else:
                        f = self._gather_edge(I, slot, ph)
                    fpost, rho, u = self._collide(f, self._omega(I, self.params))
                    if ti.static(self._absorb):
                        sig = self._absorb_rate(I)
                        if sig > 0.0:
                            u_ff = ti.Vector.zero(ti.f32, self.d)
                            u_ff[0] = self.params[2]
                            fpost += sig * (self._equilibrium(1.0, u_ff) - fpost)
                    if ti.static(self._has_force):
                        gv = ti.Vector(ti.static(list(self.cfg.body_force)), dt=ti.f32)
                        fpost += self._equilibrium(rho, u + gv / rho) - self._equilibrium(rho, u)
                    g = fpost
                if ti.static(self.lanes == 1):
                    self._write(I, fl, g, ph)
                if fl != FLUID:
                    self.side[nw, self._sid(I)] = g
                if ti.static(self._inflow):
                    if I[0] == 1:
                        self.rho_in[nw, I[1], self._zi(I)] = g.sum()

    @ti.func
    def _write(self, I, fl, g, ph: ti.template()):
        """Phase 0 pushes g to the neighbours, reversed; phase 1 writes it in place."""
        c, opp = ti.static(self._c, self._opp)
        if ti.static(ph == 1):
            self.pop.store(I, g)
        else:
            if fl == FLUID:
                for q in ti.static(range(self.q)):
                    self.pop.put_sw(self._shift(I, c[q]), opp[q], g[q])
            else:
                for q in ti.static(range(self.q)):
                    z = self._shift(I, c[q])
                    if self._inside(z):
                        if self.flag[z] != SOLID:
                            self.pop.put_sw(z, opp[q], g[q])

    @ti.kernel
    def _write_side(self, ph: ti.template()):
        """With lanes: the boundary cells' new populations, which ``_step`` left in the side
        copy, into the one copy, once every boundary cell has read it (the swapped phase's
        skew lets a cell read a place that its neighbour along z writes)."""
        for I in ti.grouped(self.flag):
            fl = self.flag[I]
            if fl == EDGE or fl == INLET:
                self._write(I, fl, self.side[1 - ph, self._sid(I)], ph)

    @ti.kernel
    def _init_eq(self, rho: ti.template()):
        for I in ti.grouped(self.flag):
            self.pop.store(I, self._equilibrium(rho[I], self.vel[I]))

    @ti.kernel
    def _fill_side(self):
        """The side copy and the inlet's density column of the standard phase."""
        for I in ti.grouped(self.flag):
            fl = self.flag[I]
            if fl == EDGE or fl == INLET:
                self.side[0, self._sid(I)] = self.pop.load(I)
            if ti.static(self._inflow):
                if I[0] == 1:
                    self.rho_in[0, I[1], self._zi(I)] = self.pop.load(I).sum()
