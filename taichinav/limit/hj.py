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

import numpy as np

from .maps import ArrivalMap, TimeToGoMap
from .settings import BAND_EVERY, BAND_NODES, LimitSettings, error_margin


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

