"""The time-optimal limit as the library gives it: one call, one map of T* on the grid.

A thin layer over :class:`taichinav.limit.hj.Limit` (``from_start``, ``to_target``) and its
:class:`~taichinav.limit.settings.LimitSettings`: :func:`solve` solves on a device field forward
from a start (T* of every target) or backward to a target (T* of every start, at one release
time or a window of them) and returns a :class:`LimitMap`; ``taichinav.solve_limit`` puts a
wake on the device and calls it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .hj import limit_for
from .settings import (
    LimitSettings,
    companion,
    error_margin,
    t_star_error,
    wall_companion,
    wall_offsets,
)


@dataclass
class LimitMap:
    """Earliest arrival times T* (D/U) on the limit's grid, inf where out of reach.

    Attributes
    ----------
    mode : "from_start" (T* of every target node from `anchor`) or "to_target" (T* of every
        start node to `anchor`)
    anchor : (dim,) the start or the target, D
    release : (n_release,) wake times of release, D/U (one for from_start)
    x, y[, z] : (nx,), (ny,)[, (nz,)] the grid's node coordinates, D (the wake's nodes, or
        finer with settings.refine)
    bounds : (dim,) swimming bounds eta, U; radius : success radius, D; max_time : D/U
    raw : the solver's map (maps.ArrivalMap or maps.TimeToGoMap), for its own methods
    coarse : the error check's map at half the resolution (settings.error_check), or None
    walls : a front's maps with the body's wall settings.WALL_SHIFTS grid steps out and in
        (settings.wall_check), or ()
    """

    mode: str
    anchor: np.ndarray
    release: np.ndarray
    axes: list
    bounds: tuple
    radius: float
    max_time: float
    settings: LimitSettings
    raw: object = field(repr=False)
    coarse: object = field(default=None, repr=False)
    walls: tuple = field(default=(), repr=False)
    field_: object = field(default=None, repr=False)
    _t_star: np.ndarray | None = field(default=None, repr=False)

    @property
    def dim(self) -> int:
        return len(self.axes)

    @property
    def x(self) -> np.ndarray:
        return self.axes[0]

    @property
    def y(self) -> np.ndarray:
        return self.axes[1]

    @property
    def z(self) -> np.ndarray | None:
        return self.axes[2] if self.dim == 3 else None

    @property
    def t_star(self) -> np.ndarray:
        """T* at every node, D/U (inf: not within max_time). from_start: (nx, ny[, nz]), the
        earliest arrival within the success radius of each target node; to_target:
        (n_release, nx, ny[, nz]), the time to go from each start node leaving at each
        release time (one release: (nx, ny[, nz]))."""
        if self._t_star is None:
            self._t_star = self._on_grid(self.raw)
        return self._t_star

    @property
    def error(self) -> np.ndarray:
        """The measured error of each T*, D/U, like t_star: |T*(h) - T*(2h)|, the same solve
        at half the resolution (settings.t_star_error; 0 where both are out of reach, inf where
        only one is), widened for a front to its differences from the walls' maps (walls).
        Without settings.error_check, the heuristic stated error instead
        (settings.error_margin: two grid cells at the slowest bound plus 10% of T*; NaN where T* is
        inf)."""
        t = self.t_star
        gaps = [t_star_error(t, self._on_grid(m), self.max_time)
                for m in ([self.coarse] if self.coarse is not None else []) + list(self.walls)]
        if gaps:
            return np.maximum.reduce(gaps)
        h = [float(a[1] - a[0]) for a in self.axes]
        return np.where(np.isfinite(t), error_margin(h, self.bounds, np.where(
            np.isfinite(t), t, 0.0)), np.nan)

    def converged(self) -> np.ndarray:
        """Bool grid like t_star: the measured error is within settings.tolerance."""
        return self.error <= self.settings.tolerance

    def certify(self, points, release: float | None = None):
        """Fly a certificate to each of (n, dim) points (solved with settings.certify): from a
        start the optimal path to each target; to a target the time-optimal feedback on this
        map's time to go from each start, leaving at `release` (default the first release
        time). A taichinav.limit.certificates.Certificates, whose nav_time is an achieved
        arrival (D/U), an upper bound on T*, and whose controls replay."""
        from .certificates import certify

        if self.mode == "to_target":
            from .certificates_feedback import certify_to_target

            if not self.settings.certify:
                raise ValueError("certificates need a map solved with settings.certify")
            pts = np.atleast_2d(np.asarray(points, float))
            rel = float(self.release[0] if release is None else release)
            return certify_to_target(self.raw, self.field_, pts, np.full(len(pts), rel),
                                     self.bounds, self.radius, self.max_time)
        targets = points
        if isinstance(self.raw, FrontMap):
            return self.raw.certify(np.atleast_2d(np.asarray(targets, float)), self.field_)
        if self.mode != "from_start" or getattr(self.raw, "history", None) is None:
            raise ValueError("certificates need a forward map (start=) solved with "
                             "settings.certify")
        return certify(self.raw, self.field_, np.atleast_2d(np.asarray(targets, float)),
                       self.bounds, self.radius)

    def _on_grid(self, raw) -> np.ndarray:
        mesh = np.stack(np.meshgrid(*self.axes, indexing="ij"), -1)
        pts = mesh.reshape(-1, self.dim)
        if self.mode == "from_start":
            t = raw.at(pts).reshape(mesh.shape[:-1])
        else:
            t = np.stack([raw.at(pts, s).reshape(mesh.shape[:-1]) for s in self.release])
            t = t[0] if len(self.release) == 1 else t
        return np.where(t <= self.max_time, t, np.inf)

    def at(self, points, release: float | None = None) -> np.ndarray:
        """T* (D/U, inf: out of reach) at (n, dim) points: targets (from_start) or starts
        leaving at `release` (to_target; default the first release time)."""
        pts = np.atleast_2d(np.asarray(points, float))
        if self.mode == "from_start":
            t = self.raw.at(pts)
        else:
            t = self.raw.at(pts, self.release[0] if release is None else release)
        return np.where(t <= self.max_time, t, np.inf)

    def reachable(self) -> np.ndarray:
        """Bool grid like t_star: T* <= max_time."""
        return np.isfinite(self.t_star)

    def to_xarray(self):
        """An xarray.Dataset: t_star and error (x, y[, z], or release, x, y[, z] for a
        to_target window), D/U; coordinates in D and D/U; the solve's settings as
        attributes."""
        import xarray as xr

        grid = ["x", "y", "z"][:self.dim]
        dims = grid if self.t_star.ndim == self.dim else ["release", *grid]
        coords = {lab: (lab, a, {"units": "D"}) for lab, a in zip(grid, self.axes)}
        if "release" in dims:
            coords["release"] = ("release", self.release, {"units": "D/U"})
        data = {"t_star": (dims, self.t_star, {"units": "D/U",
                                               "long_name": "earliest arrival time"}),
                "error": (dims, self.error, {"units": "D/U",
                                             "long_name": "the measured error of T*"})}
        attrs = {"mode": self.mode, "anchor": np.asarray(self.anchor, float),
                 "release": np.asarray(self.release, float),
                 "bounds": np.asarray(self.bounds, float), "radius": self.radius,
                 "max_time": self.max_time, "scheme": self.settings.scheme,
                 "cfl": self.settings.cfl, "refine": float(self.settings.refine),
                 "tolerance": float(self.settings.tolerance)}
        return xr.Dataset(data, coords=coords, attrs=attrs)


class FrontMap:
    """A forward front solve (taichinav.limit.front) as LimitMap's raw map: T* at any
    points, each new set of points solved (and kept) on demand."""

    def __init__(self, solver, start, release: float, max_time: float, radius: float,
                 progress: bool = False):
        self.solver, self.start, self.release = solver, np.asarray(start, float), release
        self.max_time, self.radius, self.progress = max_time, radius, progress
        self._done: dict = {}

    def _solve(self, points, radii, keep_every=None):
        key = (points.tobytes(), radii, keep_every)
        if key not in self._done:
            self._done = {key: self.solver.from_start(self.start, self.release, self.max_time,
                                                      points, radii, progress=self.progress,
                                                      keep_every=keep_every)}
        return self._done[key]

    def at(self, points) -> np.ndarray:
        pts = np.ascontiguousarray(np.atleast_2d(np.asarray(points, float))[:, :2])
        return self._solve(pts, (self.radius,)).t_star[0]

    def certify(self, targets, field):
        from .certificates import certify_front

        pts = np.ascontiguousarray(targets[:, :2])
        r = self.radius
        fa = self._solve(pts, (r, 0.7 * r, 0.4 * r), keep_every=0.05)
        return certify_front(self.solver, fa, field, pts, self.solver.eta, r)


def solve(field, start=None, target=None, release=0.0, bounds=(0.9, 0.2, 0.5),
          max_time: float = 40.0, radius: float = 1.0 / 3.0,
          settings: LimitSettings | None = None, progress: bool = False) -> LimitMap:
    """The limit on a device field (a kernels.field.GridField: the wake as the swimmers
    sample it); taichinav.solve_limit puts a Wake there and documents the parameters."""
    if (start is None) == (target is None):
        raise ValueError("give one of start (forward: T* of every target) or target "
                         "(backward: T* of every start)")
    settings = settings or LimitSettings()
    dim = field.dim
    bounds = tuple(float(b) for b in bounds)[:dim]
    if len(bounds) < dim:
        raise ValueError(f"bounds needs {dim} values, got {len(bounds)}")
    lim = limit_for(field, bounds, settings)
    axes = [lim.origin[d] + lim.spacing[d] * np.arange(lim.shape[d]) for d in range(dim)]
    solvers = [lim] + ([limit_for(field, bounds, companion(settings))]
                       if settings.error_check else [])
    maps = []
    rel = np.atleast_1d(np.asarray(release, float))
    front = start is not None and dim == 2 and settings.forward == "front"
    if front:  # T* at the wake's own nodes (a front has no grid of its own)
        axes = [field.origin[d] + field.spacing[d] * np.arange(field.grid_shape[d])
                for d in range(dim)]
    for k, sv in enumerate(solvers):
        if front:
            from .front import front_solver

            st = settings if k == 0 else companion(settings)
            anchor = np.asarray(start, float)[:dim]
            if len(rel) != 1:
                raise ValueError("a forward solve (start=) takes one release time")
            maps.append(FrontMap(front_solver(field, bounds, st, float(radius)), anchor,
                                 float(rel[0]), float(max_time), float(radius), progress))
            mode = "from_start"
            continue
        if start is not None:
            anchor = np.asarray(start, float)[:dim]
            if len(rel) != 1:
                raise ValueError("a forward solve (start=) takes one release time")
            maps.append(sv.from_start(anchor, float(rel[0]), float(max_time), float(radius),
                                      progress=progress, history_interval=(
                                          0.05 if settings.certify and k == 0 else None)))
            mode = "from_start"
        else:
            anchor = np.asarray(target, float)[:dim]
            lo, hi = float(rel.min()), float(rel.max())
            keep = hi + float(max_time) if settings.certify and k == 0 else None  # flights
            maps.append(sv.to_target(anchor, lo, hi, float(max_time), float(radius),
                                     keep_until=keep, progress=progress))
            mode = "to_target"
    walls = ()
    if front and settings.error_check and settings.wall_check and field.has_body:
        from .front import front_solver

        st = wall_companion(settings)
        walls = tuple(FrontMap(front_solver(field, bounds, st, float(radius), offset), anchor,
                               float(rel[0]), float(max_time), float(radius), progress)
                      for offset in wall_offsets(field))
    if mode == "to_target":
        s = np.asarray(maps[0].s, float)  # kept beyond the window for the flights
        rel = s[s <= rel.max() + 1e-9] if rel.max() > rel.min() else rel[:1]
    return LimitMap(mode=mode, anchor=anchor, release=rel, axes=axes, bounds=bounds,
                    radius=float(radius), max_time=float(max_time), settings=settings,
                    raw=maps[0], coarse=maps[1] if len(maps) > 1 else None, walls=walls,
                    field_=field)
