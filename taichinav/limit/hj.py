"""The time-optimal limit: earliest arrival times by Hamilton-Jacobi level sets.

For the swimmer x' = v(x, t) + u with |u_i| <= eta_i, on the field the swimmers sample (its
grid, interpolation, body and edges; a periodic span wraps):

* :meth:`Limit.from_start` — forward from one start released at t0: T*(p), the earliest time
  at which a swimmer can come within the success radius of p, for every target p at once;
* :meth:`Limit.to_target` — backward to one target: the time to go tau(x, s) = W(x, s) - s
  of a swimmer leaving x at time s, for every start x and every departure time s in a window
  at once. It is the `to_target` map for every release phase, the cost-to-go an MPC can add
  at the end of its horizon, and what the time-optimal feedback descends.

No controller can beat these times up to the solver's error (:func:`error_margin`). Kernels
in taichinav.kernels.hj; the scheme (HJ-WENO5, exact Godunov flux, TVD-RK3) is described
there and in docs/reachability.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LimitSettings:
    """How the HJ solver discretises (the grid is the field's own).

    scheme : "weno5" (fifth-order HJ-WENO) or "upwind1" (first order; for checks)
    cfl : Courant number of the TVD-RK3 step (default 1, the strong-stability limit of
        TVD-RK3 with a monotone flux; on the default 2D wake 0.5 gives the same times to
        0.01 D/U at the 99th percentile)
    save_interval : D/U between the saved slices of the backward time to go
    start_cells : the forward solve starts from the box a swimmer reaches from the start
        in a short time, whose narrowest side spans so many grid steps (a point is not
        resolved; Limit._start_box)
    band_cells : the forward level set is clamped to +-band_cells grid steps; the flat
        plateaus beyond are not updated (they cannot move), which is most of the grid
    refine : HJ grid steps per step of the wake's grid (1: its nodes; 0.5: every other
        node, the coarse companion of an error check). A reachable set thinner than about
        three grid steps is lost by the scheme (docs/reachability.md); refine 2 halves that
        width at about 2^dim times the cost of a forward map
    reset_interior : the forward solve resets the reached set beyond BAND_NODES of its front
        to the clamp (below); False updates every node, for checks
    reinit_every, reinit_iterations : every so many steps the forward level set is brought
        back to a distance to its front by so many pseudo-time steps (0: never)
    error_check : solve a second time at half the resolution (refine / 2) and state each
        T*'s error as the difference (taichinav.limit.tstar.t_star_error)
    tolerance : D/U; a T* whose stated error is larger is reported as not converged
    certify : back every reached target of a forward map with a flown optimal path
        (taichinav.limit.certificates)
    forward : how a 2D map from a start is solved: "level_set" (the grid, above) or "front"
        (taichinav.limit.front: the reached set's boundary tracked as a curve of extremals,
        FRONT_SPACING success radii / refine apart, stepped by FRONT_CFL such gaps at the
        fastest speed; no grid to lose a filament). 3D maps and the backward time to go
        always use the level set.
    """

    scheme: str = "weno5"
    cfl: float = 1.0
    save_interval: float = 0.1
    start_cells: float = 2.0
    band_cells: float = 6.0
    refine: int = 1
    reset_interior: bool = True
    reinit_every: int = 0
    reinit_iterations: int = 8
    error_check: bool = True
    tolerance: float = 0.25
    certify: bool = True
    forward: str = "level_set"

    def __post_init__(self):
        if self.scheme not in ("weno5", "upwind1"):
            raise ValueError(f"limit scheme must be weno5 or upwind1, got {self.scheme!r}")
        if not 0.0 < self.cfl <= 1.0:
            raise ValueError(f"limit cfl must be in (0, 1], got {self.cfl}")
        if self.save_interval <= 0:
            raise ValueError("limit save_interval must be positive")
        if self.forward not in ("level_set", "front"):
            raise ValueError(f"limit forward must be level_set or front, got {self.forward!r}")
        if self.tolerance <= 0:
            raise ValueError(f"limit tolerance must be positive, got {self.tolerance}")
        if not (self.refine == 0.5 or (float(self.refine).is_integer() and self.refine >= 1)):
            raise ValueError(f"limit refine must be 0.5 or a positive integer, got "
                             f"{self.refine}")


# The forward solve keeps phi as it is within BAND_NODES nodes of its front and flattens the
# reached set beyond to -cap (kernels.hj.LevelSet.flatten_far), every BAND_EVERY steps: the
# front moves under a node per step (CFL <= 1), so the WENO stencil (3 nodes) of every node
# the front reaches before the next flattening holds values as the scheme left them. On the
# default 2D wake this halves the forward map's cost; its times move by under 0.15 D/U at
# 99.8% of the nodes (a third of the stated error's floor).
BAND_NODES = 8
BAND_EVERY = 4

FRONT_SPACING = 0.15  # the front's largest gap between neighbours at refine 1, in radii
FRONT_CFL = 1.5  # its RK4 step at refine 1: so many gaps at the fastest speed (|v| + |eta|)

RELATIVE_ERROR = 0.1  # the part of the stated error that grows with the arrival time

def companion(settings: LimitSettings) -> LimitSettings:
    """The settings of the error check's second solve: half the resolution, no check of its
    own, no certificates."""
    from dataclasses import replace

    if settings.refine < 1:
        raise ValueError("an error check needs refine >= 1 (its companion solves at refine / 2)")
    return replace(settings, refine=settings.refine / 2 if settings.refine > 1 else 0.5,
                   error_check=False, certify=False)


def t_star_error(fine, coarse, max_time: float) -> np.ndarray:
    """The stated error of each T* (D/U): |T*(h) - T*(2h)|, the two solves' difference; 0
    where both put the target beyond max_time; inf where one puts it within max_time and the
    other beyond (reachability itself is not settled there)."""
    fine, coarse = np.asarray(fine, float), np.asarray(coarse, float)
    out_f, out_c = ~(fine <= max_time), ~(coarse <= max_time)
    with np.errstate(invalid="ignore"):
        err = np.abs(fine - coarse)
    err = np.where(out_f & out_c, 0.0, err)
    return np.where(out_f != out_c, np.inf, err)


# Raised whenever a change to the scheme changes the times it gives: a stored limit solved by
# another revision is recomputed (limit.identity). 2: first-order slopes beside the body and
# the edges in the backward solve (WENO overshot on the cap there and made spurious zeros).
# 3: T* over the whole success disk (not less the start disk's radius), 0 from a start inside
# it; the forward level set reinitialised. 4: the front's wall points held on the wall, its
# insertions in one pass. 5: the front stepped SUBSTEPS steps between refinements, its wall's
# departures emitted inside them, the ends of a pruned run joined. 6: certificates flown
# aiming at the path's next point, guarded off the body (limit.certificates.fly).
SOLVER_REVISION = 6


def error_margin(spacing, bounds, t: float = 0.0) -> float:
    """The solver's stated error on an arrival time t (D/U): the time the slowest axis takes
    to cross two grid cells, 2 max(h) / min(eta), plus 10% of t. The second part covers the
    backward time to go, which smears the jumps it has where the swimmer cannot out-run the
    flow and so drifts above the forward solve and the time-optimal feedback (by up to 5% on
    the analytic street at 0.05 D, tests/test_time_optimal.py, tests/test_hj.py). A target is
    certified unreachable only when T* exceeds max_time by more than its margin."""
    return 2.0 * max(spacing) / min(bounds) + RELATIVE_ERROR * t


@dataclass
class ArrivalMap:
    """Forward solve from one start: first arrival times of the reached set at the nodes.

    arrival : (nx, ny[, nz]) float32, D/U after release; inf where never reached
    origin, spacing : the grid (D); start : (dim,) D; release : wake time of release, D/U
    radius : success radius (D) and start_radius : the start disk's (D)
    periodic_span : span (D) when z wraps, else 0
    """

    arrival: np.ndarray
    origin: tuple
    spacing: tuple
    start: np.ndarray
    release: float
    radius: float
    start_radius: float
    periodic_span: float
    max_time: float
    wall_seconds: float = 0.0
    steps: int = 0
    history: np.ndarray | None = None
    history_times: np.ndarray | None = None

    def at(self, targets: np.ndarray) -> np.ndarray:
        """T*(p) (D/U) for (n, dim) targets p: the earliest arrival anywhere within the
        success radius of p; inf where none arrives by max_time; 0 where the start itself
        lies within the success radius of p.

        The solve starts from the box the swimmer reaches in a short time (Limit._start_box:
        exact in a uniform current). An earlier start disk with the success radius shrunk by
        its radius was exact in a uniform current too, but in the wake it skipped passes
        within the full radius: 21.4 D/U where a flown path arrives in 2.6."""
        targets = np.asarray(targets, float)
        t = disk_min(self.arrival, self.origin, self.spacing, targets, self.radius,
                     self.periodic_span)
        return np.where(self.start_inside(targets), 0.0, t)

    def start_inside(self, targets: np.ndarray) -> np.ndarray:
        """(n,) bool: the start lies within the success radius of each target (T* = 0)."""
        return separation(np.asarray(targets, float), self.start,
                          self.periodic_span) <= self.radius

    def arrival_node(self, targets: np.ndarray) -> np.ndarray:
        """(n, dim) D: the node within the success radius of each target where the
        earliest arrival T*(p) is taken; NaN where none is reached."""
        return disk_argmin(self.arrival, self.origin, self.spacing,
                           np.asarray(targets, float), self.radius, self.periodic_span)


@dataclass
class TimeToGoMap:
    """Backward solve to one target: tau(x, s) at saved departure times.

    tau : (n_s, nx, ny[, nz]) float32, D/U; equal to `cap` where the target cannot be
        reached within the time allowed
    s : (n_s,) departure wake times, D/U (uniform)
    """

    tau: np.ndarray
    s: np.ndarray
    origin: tuple
    spacing: tuple
    target: np.ndarray
    radius: float
    cap: float
    periodic_span: float
    wall_seconds: float = 0.0
    steps: int = 0

    def at(self, starts: np.ndarray, s) -> np.ndarray:
        """Time to go (D/U) from (n, dim) starts leaving at wake times s (scalar or (n,));
        inf where it is not below the cap (unreachable within the time allowed)."""
        starts = np.asarray(starts, float)
        s = np.broadcast_to(np.asarray(s, float), (len(starts),))
        if np.any(s < self.s[0] - 1e-6) or np.any(s > self.s[-1] + 1e-6):
            raise ValueError(f"departure times must lie in the solved window "
                             f"[{self.s[0]:.3f}, {self.s[-1]:.3f}] D/U")
        val = interpolate(self.tau, self.s[0], self.s[1] - self.s[0] if len(self.s) > 1
                          else 1.0, self.origin, self.spacing, starts, s, self.periodic_span)
        val = np.where(separation(starts, self.target, self.periodic_span) <= self.radius,
                       0.0, val)  # a start inside the target's disk has arrived
        return np.where(val < self.cap - 1e-3, val, np.inf)


def separation(points, anchor, span=0.0) -> np.ndarray:
    """(n,) distance from (n, dim) points to one (dim,) anchor, D (minimum image along a
    periodic span)."""
    points = np.atleast_2d(np.asarray(points, float))
    anchor = np.asarray(anchor, float)
    dim = min(points.shape[1], len(anchor))
    e = points[:, :dim] - anchor[:dim]
    if dim == 3 and span > 0:
        e[:, 2] -= np.round(e[:, 2] / span) * span
    return np.sqrt((e * e).sum(1))


def disk_min(arrival, origin, spacing, points, radius, span=0.0) -> np.ndarray:
    """min of `arrival` over the grid nodes within `radius` of each point (inf if none)."""
    return _disk_search(arrival, origin, spacing, points, radius, span)[0]


def disk_argmin(arrival, origin, spacing, points, radius, span=0.0) -> np.ndarray:
    """(n, dim) position (D) of the node within `radius` of each point where `arrival` is
    least; NaN where every node there is inf."""
    best, node = _disk_search(arrival, origin, spacing, points, radius, span)
    pos = np.asarray(origin, float) + node * np.asarray(spacing, float)
    pos[~np.isfinite(best)] = np.nan
    return pos


def _disk_search(arrival, origin, spacing, points, radius, span=0.0):
    arrival = np.asarray(arrival)
    dim = arrival.ndim
    h = np.asarray(spacing, float)
    o = np.asarray(origin, float)
    shape = np.asarray(arrival.shape)
    rel = (points[:, :dim] - o) / h
    base = np.floor(rel).astype(np.int64)
    reach = np.ceil(radius / h).astype(int) + 1
    best = np.full(len(points), np.inf)
    node = np.zeros((len(points), dim), np.int64)
    offs = np.stack(np.meshgrid(*[np.arange(-r, r + 2) for r in reach], indexing="ij"),
                    -1).reshape(-1, dim)
    for off in offs:
        idx = base + off
        d = (idx - rel) * h
        ok = np.ones(len(points), bool)
        for a in range(dim):
            if a == 2 and span > 0:
                idx[:, a] %= shape[a]
                d[:, a] -= np.round(d[:, a] / span) * span
            else:
                ok &= (idx[:, a] >= 0) & (idx[:, a] < shape[a])
        ok &= (d ** 2).sum(1) <= radius ** 2 + 1e-12
        if not ok.any():
            continue
        val = arrival[tuple(idx[ok].T)]
        better = np.zeros(len(points), bool)
        better[ok] = val < best[ok]
        best[better] = arrival[tuple(idx[better].T)]
        node[better] = idx[better]
    return best, node


def interpolate(tau, s0, ds, origin, spacing, points, s, span=0.0) -> np.ndarray:
    """Multilinear interpolation of (n_s, *grid) tau at (n, dim) points and (n,) times."""
    dim = tau.ndim - 1
    shape = np.asarray(tau.shape[1:])
    rel = (np.asarray(points)[:, :dim] - np.asarray(origin)) / np.asarray(spacing)
    srel = np.clip((np.asarray(s) - s0) / ds, 0, tau.shape[0] - 1)
    coords = np.concatenate([srel[:, None], rel], 1)
    full = np.concatenate([[tau.shape[0]], shape])
    base = np.floor(coords).astype(np.int64)
    frac = coords - base
    periodic = [False] + [a == 2 and span > 0 for a in range(dim)]
    for a in range(dim + 1):
        if periodic[a]:
            base[:, a] %= full[a]
        else:
            base[:, a] = np.clip(base[:, a], 0, full[a] - 2 if full[a] > 1 else 0)
            frac[:, a] = np.clip(coords[:, a] - base[:, a], 0.0, 1.0)
    out = np.zeros(len(points))
    for corner in range(1 << (dim + 1)):
        idx = []
        w = np.ones(len(points))
        for a in range(dim + 1):
            bit = (corner >> a) & 1
            i = base[:, a] + bit
            if periodic[a]:
                i %= full[a]
            else:
                i = np.minimum(i, full[a] - 1)
            idx.append(i)
            w *= frac[:, a] if bit else 1.0 - frac[:, a]
        out += w * tau[tuple(idx)]
    return out


class Limit:
    """The time-optimal solver on one device field (a GridField), kernels compiled once.

    Parameters
    ----------
    field : taichinav.kernels.field.GridField
        The wake on the device, as the swimmers sample it; the HJ grid is its node grid.
    bounds : (dim,) eta, U
    settings : LimitSettings
    """

    def __init__(self, field, bounds, settings: LimitSettings | None = None):
        self.field = field
        self.dim = field.dim
        self.bounds = tuple(float(b) for b in bounds[: self.dim])
        if min(self.bounds) <= 0:
            raise ValueError("the time-optimal limit needs positive bounds on every axis")
        self.settings = settings or LimitSettings()
        k = float(self.settings.refine)
        periodic = [d == 2 and field.span_periodic for d in range(self.dim)]
        if k < 1 and any(per and n % 2 for n, per in zip(field.grid_shape, periodic)):
            raise ValueError("limit refine 0.5 needs an even number of nodes along the span")
        self.shape = tuple(int(n * k) if per else int((n - 1) * k) + 1
                           for n, per in zip(field.grid_shape, periodic))
        self.origin = field.origin
        self.spacing = tuple(h / k for h in field.spacing)
        self.span = field.span if field.span_periodic else 0.0
        self._solvers: dict = {}
        self._max_rate = None

    @property
    def margin(self) -> float:
        """The stated error of an arrival time near 0, D/U (:func:`error_margin`)."""
        return error_margin(self.spacing, self.bounds)

    def margin_at(self, t) -> float:
        """The stated error of an arrival time t, D/U."""
        return error_margin(self.spacing, self.bounds, t)

    def _solver(self, backward: bool, n_slices: int = 1):
        from ..kernels.hj import LevelSet

        key = (backward, n_slices)
        if key not in self._solvers:
            ls = LevelSet(self.field, self.shape, self.origin, self.spacing, self.bounds,
                          backward=backward, scheme=self.settings.scheme, n_slices=n_slices,
                          on_field_nodes=self.settings.refine == 1)
            ls.mark_body()
            ls.mark_walls()
            self._solvers[key] = ls
        return self._solvers[key]

    def last_value(self, backward: bool = False) -> np.ndarray:
        """The value on the grid at the end of the last solve: the forward level set (D) or
        the backward time to go at the earliest departure (D/U), (nx, ny[, nz]) float32."""
        ls = next((s for (b, _), s in self._solvers.items() if b == backward), None)
        if ls is None:
            raise ValueError("no solve of that direction has run on this Limit")
        out = np.zeros(self.shape, np.float32)
        ls.copy_value(out)
        return out

    def time_step(self) -> float:
        """The CFL step, D/U: cfl / max over the wake of sum_i (|v_i| + eta_i) / h_i (the
        largest sum at any node and time, not the sum of each axis's largest)."""
        if self._max_rate is None:
            ls = next(iter(self._solvers.values()), None) or self._solver(False)
            self._max_rate = 1.01 * ls.max_rate()  # margin for the f32 sum
        return self.settings.cfl / self._max_rate

    def _narrow_band(self, ls, cap):
        """Flatten the forward level set beyond BAND_NODES of its front (kernels.hj)."""
        ls.mark_front()
        src, dst = ls.near, ls.near_tmp
        for d in range(self.dim):
            ls.dilate(src, dst, d, BAND_NODES)
            src, dst = dst, src
        if src is not ls.near:  # an odd number of axes: the band is in near_tmp
            ls.dilate(src, ls.near, 0, 0)
        ls.flatten_far(cap)

    def _reinitialise(self, ls, cap):
        """Bring the forward level set back to a distance to its front within the band
        (kernels.hj.LevelSet.reinit_step; phi0 is held in stage_b)."""
        n = self.settings.reinit_iterations
        if n <= 0:
            return
        ls.mark_active(cap)
        ls.copy_padded(ls.phi, ls.stage_b)
        dtau = 0.5 * min(self.spacing)
        src, dst = ls.phi, ls.stage_a
        for _ in range(n):
            ls.reinit_step(src, dst, ls.stage_b, dtau, cap)
            src, dst = dst, src
        if src is not ls.phi:
            ls.copy_padded(src, ls.phi)
        ls.copy_padded(ls.phi, ls.stage_a)
        ls.copy_padded(ls.phi, ls.stage_b)

    def _march(self, ls, t, dt, sign, cap):
        """One TVD-RK3 step of ls from wake time t (sign -1: backward in wake time)."""
        ls.mark_active(cap)
        ls.stage(ls.phi, ls.stage_a, t, dt, 0.0, 1.0, cap)
        ls.stage(ls.stage_a, ls.stage_b, t + sign * dt, dt, 0.75, 0.25, cap)
        ls.stage(ls.stage_b, ls.stage_a, t + sign * 0.5 * dt, dt, 1.0 / 3.0, 2.0 / 3.0, cap)

    def evolve(self, phi0: np.ndarray, release: float, duration: float,
               cap: float = 1e6) -> np.ndarray:
        """Advance any forward level set phi0 ((nx, ny[, nz]), reached where <= 0) from wake
        time `release` for `duration` D/U; returns the final level set (clamped to +-cap)."""
        ls = self._solver(False)
        ls.init_value(np.ascontiguousarray(phi0, np.float32), float(cap))
        n = max(1, math.ceil(duration / self.time_step()))
        dt = duration / n
        for k in range(n):
            self._march(ls, release + k * dt, dt, +1.0, float(cap))
            ls.commit(ls.stage_a, (k + 1) * dt, dt)
        return self.last_value()

    def _start_box(self, start, release: float, cap: float):
        """The forward solve's initial set: what a swimmer released at `start` reaches in a
        short time tau0, a box of half-widths eta_i tau0 around the start carried tau0 by the
        flow (exact in a uniform current; a point is not resolved), tau0 chosen so that its
        narrowest side spans start_cells grid steps. Returns (phi0, arrival0, tau0): the box's
        signed distance on the grid (clamped to +-cap), the first time each node inside it is
        covered (at the box's mean drift; inf outside) and tau0 (D/U)."""
        eta = np.asarray(self.bounds, float)
        h = np.asarray(self.spacing, float)
        tau0 = float(self.settings.start_cells * h.max() / eta.min())
        # the start carried by the flow (no control) over tau0: RK4 in 8 substeps
        p = np.asarray(start, float)[None, :].copy()
        vel = np.zeros((1, self.dim), np.float32)
        flags = np.zeros(1, np.int32)

        def v(x, t):
            self.field.probe(x.astype(np.float32), np.array([t], np.float32), vel, flags)
            return vel.astype(float)

        sub = 8
        ds = tau0 / sub
        for j in range(sub):
            t = release + j * ds
            k1 = v(p, t)
            k2 = v(p + 0.5 * ds * k1, t + 0.5 * ds)
            k3 = v(p + 0.5 * ds * k2, t + 0.5 * ds)
            k4 = v(p + ds * k3, t + ds)
            p = p + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        drift = (p[0] - np.asarray(start, float)) / tau0
        axes = [self.origin[d] + h[d] * np.arange(n) for d, n in enumerate(self.shape)]
        grid = np.meshgrid(*axes, indexing="ij")
        half = eta * tau0
        q, lo = [], []
        for d in range(self.dim):
            rel = grid[d] - float(start[d])  # from the start, minimum image on a span
            if d == 2 and self.span > 0:
                rel = rel - np.round(rel / self.span) * self.span
            off = rel - drift[d] * tau0  # from the box's centre
            if d == 2 and self.span > 0:
                off = off - np.round(off / self.span) * self.span
            q.append(np.abs(off) - half[d])
            # first time the growing box |rel - drift t| <= eta t covers the node on axis d
            speed = np.where(rel >= 0, drift[d] + eta[d], eta[d] - drift[d])
            with np.errstate(divide="ignore", invalid="ignore"):
                lo.append(np.where(speed > 0, np.abs(rel) / speed, np.inf))
        q = np.stack(q)
        outside = np.sqrt((np.maximum(q, 0.0) ** 2).sum(0))
        phi0 = np.clip(outside + np.minimum(q.max(0), 0.0), -cap, cap).astype(np.float32)
        first = np.clip(np.max(np.stack(lo), 0), 0.0, tau0)
        arrival0 = np.where(phi0 <= 0.0, first, np.inf).astype(np.float32)
        return phi0, arrival0, tau0

    def from_start(self, start, release: float, max_time: float, radius: float,
                   progress: bool = False, history_interval: float | None = None
                   ) -> ArrivalMap:
        """Forward solve: earliest arrival at every node from `start` released at wake time
        `release`, up to max_time (D/U).

        history_interval : keep the level set every so many D/U after release (float16, in
            ArrivalMap.history with its times): what the optimal paths are backtracked on
            (taichinav.limit.certificates). None keeps none.
        """
        from tqdm import tqdm

        ls = self._solver(False)
        h = max(self.spacing)
        cap = self.settings.band_cells * h  # ghosts and body at +cap
        start = np.asarray(start, np.float32)[: self.dim]
        phi0, arrival0, tau0 = self._start_box(start, float(release), cap)
        ls.init_value(phi0, cap)
        ls.arrival.from_numpy(arrival0)
        n = max(1, math.ceil(max(max_time - tau0, 0.0) / self.time_step()))
        dt = max(max_time - tau0, 0.0) / n
        t0 = time.perf_counter()
        bar = tqdm(total=n, desc="time-optimal limit (forward)", unit="step",
                   disable=not progress, leave=False)
        steps = 0
        history, times = [], []
        buf = np.zeros(self.shape, np.float32)

        def keep(t_after):
            ls.copy_value(buf)
            history.append(buf.astype(np.float16))
            times.append(t_after)

        if history_interval:
            keep(tau0)
        for k in range(n):
            t = release + tau0 + k * dt
            if self.settings.reset_interior and k % BAND_EVERY == 0:
                self._narrow_band(ls, cap)
            if self.settings.reinit_every and k % self.settings.reinit_every == 0 and k:
                self._reinitialise(ls, cap)
            self._march(ls, t, dt, +1.0, cap)
            ls.commit(ls.stage_a, tau0 + (k + 1) * dt, dt)
            steps += 1
            bar.update(1)
            if history_interval and tau0 + (k + 1) * dt >= len(times) * history_interval - 1e-9:
                keep(tau0 + (k + 1) * dt)
            if (k + 1) % 200 == 0 and ls.count_unreached() == 0 and not history_interval:
                break
        bar.close()
        return ArrivalMap(arrival=ls.arrival.to_numpy(), origin=self.origin,
                          spacing=self.spacing, start=start, release=float(release),
                          radius=float(radius), start_radius=0.0, periodic_span=self.span,
                          max_time=float(max_time), wall_seconds=time.perf_counter() - t0,
                          steps=steps,
                          history=np.stack(history) if history else None,
                          history_times=np.asarray(times) if history else None)

    def to_target(self, target, s_lo: float, s_hi: float, max_time: float, radius: float,
                  keep_until: float | None = None, progress: bool = False) -> TimeToGoMap:
        """Backward solve: time to go to `target` from every node for departures s in
        [s_lo, s_hi] (D/U), capped at max_time.

        The solve starts at s_hi + max_time, where nothing can still arrive in time, so every
        value it keeps is exact (a departure at s has until s + max_time). Slices are kept every
        settings.save_interval from s_lo up to keep_until (default s_hi; a controller that
        needs the time to go all along its swimmers' lives passes s_hi + max_time).
        """
        from tqdm import tqdm

        if s_hi < s_lo:
            raise ValueError("to_target needs s_lo <= s_hi")
        ds = self.settings.save_interval
        s_end = s_hi + max_time
        n_total = int(math.ceil((s_end - s_lo) / ds - 1e-9)) + 1
        s_end = s_lo + (n_total - 1) * ds
        keep_until = s_hi if keep_until is None else min(float(keep_until), s_end)
        n_keep = min(int(math.ceil((keep_until - s_lo) / ds - 1e-9)) + 1, n_total)
        ls = self._solver(True, n_keep)
        target = np.asarray(target, np.float32)[: self.dim]
        cap = float(max_time)
        ls.init_backward(target, float(radius), cap)
        sub = max(1, math.ceil(ds / self.time_step()))
        dt = ds / sub
        t0 = time.perf_counter()
        bar = tqdm(total=(n_total - 1) * sub, desc="time-optimal limit (backward)",
                   unit="step", disable=not progress, leave=False)
        k = n_total - 1
        if k < n_keep:
            ls.save_slice(k)
        steps = 0
        while k > 0:
            for j in range(sub):
                s = s_lo + k * ds - j * dt
                self._march(ls, s, dt, -1.0, cap)
                ls.commit(ls.stage_a, 0.0, dt)
                steps += 1
            k -= 1
            bar.update(sub)
            if k < n_keep:
                ls.save_slice(k)
        bar.close()
        tau = ls.slices.to_numpy()
        return TimeToGoMap(tau=tau, s=s_lo + ds * np.arange(n_keep), origin=self.origin,
                           spacing=self.spacing, target=target, radius=float(radius),
                           cap=cap, periodic_span=self.span,
                           wall_seconds=time.perf_counter() - t0, steps=steps)


# Taichi fields are never freed before ti.reset and each LevelSet compiles its kernels: one
# Limit per (field, bounds, settings) for the process, so a sweep of runs reuses them.
_LIMITS: dict = {}


def limit_for(field, bounds, settings: LimitSettings | None = None) -> Limit:
    """The process's Limit on this device field with these bounds and settings."""
    settings = settings or LimitSettings()
    key = (id(field), tuple(float(b) for b in bounds[: field.dim]), settings)
    if key not in _LIMITS:
        _LIMITS[key] = Limit(field, bounds, settings)
    return _LIMITS[key]

