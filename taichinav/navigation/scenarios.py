"""Start/target scenarios: the paper's wake crossing, explicit lists, and start grids.

Scenario arrays are plain numpy (no Taichi): start and target (N, dim) in D, release_time (N,)
in D/U (wake time at which the swimmer starts), group (N,) the shedding-phase index, pair (N,)
the start/target pair index shared by all phases (and by the 2D and 3D runs of one study).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, ScenarioConfig
from ..wake.file import Wake


@dataclass
class Scenarios:
    start: np.ndarray
    target: np.ndarray
    release_time: np.ndarray
    group: np.ndarray
    pair: np.ndarray

    @property
    def n(self) -> int:
        return len(self.release_time)


def crossing_pairs(cfg: ScenarioConfig) -> tuple[np.ndarray, np.ndarray]:
    """The wake-crossing pairs, (count, 3) starts and targets in 3D coordinates.

    Start y < 0 and target y > 0 (either side of the wake), x anywhere in the wake range,
    start and target on the same z plane. The same seed gives the same pairs in 2D and 3D
    (a 2D study drops z).
    """
    rng = np.random.default_rng(cfg.seed)
    n = int(cfg.count)
    xs = rng.uniform(*cfg.x_range, n)
    ys = rng.uniform(*cfg.start_y, n)
    xt = rng.uniform(*cfg.x_range, n)
    yt = rng.uniform(*cfg.target_y, n)
    z = rng.uniform(*cfg.z_range, n)
    return np.stack([xs, ys, z], 1), np.stack([xt, yt, z], 1)


def shedding_period(wake: Wake) -> float:
    """The dominant shedding period of a wake, D/U.

    The file's period for periodic wakes, else 1/St from the file's 'strouhal' attribute, else
    the dominant frequency of the transverse velocity at x = 3 D, y = 0 (mid-span).
    """
    if wake.time_periodic and wake.period:
        return float(wake.period)
    st = wake.attrs.get("strouhal")
    if st is not None and np.isfinite(st) and st > 0:
        return 1.0 / float(st)
    if len(wake.t) < 16:
        raise ValueError("cannot find the shedding period: the wake has too few snapshots "
                         "and no 'strouhal' attribute")
    sig = _probe_series(wake)
    sig = (sig - sig.mean()) * np.hanning(len(sig))
    pad = 8 * len(sig)
    spec = np.abs(np.fft.rfft(sig, pad))
    freq = np.fft.rfftfreq(pad, wake.dt)
    spec[0] = 0
    f = freq[int(np.argmax(spec))]
    if f <= 0:
        raise ValueError("cannot find the shedding period: no oscillation at x = 3 D")
    return 1.0 / f


def _probe_series(wake: Wake) -> np.ndarray:
    i = int(np.argmin(np.abs(wake.x - 3.0)))
    j = int(np.argmin(np.abs(wake.y - 0.0)))
    if wake.dim == 2:
        return np.asarray(wake.velocity[:, i, j, 1], np.float64)
    return np.asarray(wake.velocity[:, i, j, :, 1], np.float64).mean(axis=1)


def phase_origin(wake: Wake) -> float:
    """Wake time of shedding phase 0: the first upward zero crossing, at or after the first
    snapshot, of the transverse velocity at x = 3 D, y = 0 (span-averaged in 3D).

    Releasing at phase_origin + j T_p / phases puts swimmers of a 2D and a 3D study at the same
    shedding phase, as the paper does, although the two wakes' clocks differ."""
    if len(wake.t) < 3:
        return float(wake.t[0])
    v = _probe_series(wake)
    v = v - v.mean()
    up = np.flatnonzero((v[:-1] < 0) & (v[1:] >= 0))
    if up.size == 0:
        return float(wake.t[0])
    k = int(up[0])
    frac = -v[k] / (v[k + 1] - v[k])
    return float(wake.t[k] + frac * (wake.t[k + 1] - wake.t[k]))


def pairs(cfg: ScenarioConfig, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The (npair, dim) starts and targets of a scenario config, before the phases."""
    if cfg.kind == "wake_crossing":
        starts, targets = crossing_pairs(cfg)
    elif cfg.kind == "reach_grid":
        starts, targets = reach_grid(cfg)
    else:
        starts = _as_points(cfg.starts, "scenarios.starts")
        targets = _as_points(cfg.targets, "scenarios.targets")
    if dim == 2:
        starts, targets = starts[:, :2], targets[:, :2]
    return starts, targets


def build(cfg: ScenarioConfig, wake: Wake) -> Scenarios:
    """Scenarios for one wake: every pair released at each of cfg.phases shedding phases.
    Starts and targets outside the wake's box or inside the body are refused first
    (check_in_wake)."""
    dim = wake.dim
    starts, targets = pairs(cfg, dim)
    check_in_wake(cfg, starts, targets, wake)
    phases = int(cfg.phases)
    period = shedding_period(wake) if phases > 1 else 1.0
    npair = len(starts)
    t0 = phase_origin(wake) + float(cfg.release_offset)
    release = np.concatenate([np.full(npair, t0 + j * period / phases) for j in range(phases)])
    group = np.repeat(np.arange(phases, dtype=np.int32), npair)
    pair = np.tile(np.arange(npair, dtype=np.int32), phases)
    return Scenarios(start=np.tile(starts, (phases, 1)).astype(np.float32),
                     target=np.tile(targets, (phases, 1)).astype(np.float32),
                     release_time=release, group=group, pair=pair)


def grid_points(cfg: ScenarioConfig) -> tuple[np.ndarray, np.ndarray]:
    """The (nx,) and (ny,) node coordinates of a reach_grid."""
    nx, ny = (int(a) for a in cfg.grid_shape)
    return np.linspace(*cfg.grid_x, nx), np.linspace(*cfg.grid_y, ny)


def reach_grid(cfg: ScenarioConfig) -> tuple[np.ndarray, np.ndarray]:
    """Reachability scenarios: every grid node (row-major over x then y) paired with the
    anchor, as starts heading for it (to_target) or as targets from it (from_start)."""
    gx, gy = grid_points(cfg)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    anchor = np.asarray(cfg.anchor, np.float64)
    z = anchor[2] if len(anchor) == 3 else 0.0
    nodes = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1)
    fixed = np.broadcast_to(np.array([anchor[0], anchor[1], z]), nodes.shape).copy()
    return (nodes, fixed) if cfg.mode == "to_target" else (fixed, nodes)


def _as_points(pts, name) -> np.ndarray:
    """(n, 3) points; 2-component points lie on z = 0."""
    a = np.asarray(pts, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValueError(f"{name} must be a list of 2- or 3-component points")
    if a.shape[1] == 2:
        a = np.concatenate([a, np.zeros((len(a), 1))], 1)
    return a


def outside_box(points: np.ndarray, wake: Wake) -> np.ndarray:
    """(n,) bool: points (n, >= dim) outside the region the wake samples, where a swimmer
    "leaves the field" (its x and y axes, and z unless the span is periodic), as
    kernels.field.GridField.cell flags them."""
    pts = np.asarray(points, np.float32).astype(np.float64)
    out = np.zeros(len(pts), bool)
    for d, ax in enumerate(wake.axes):
        if d == 2 and wake.span_periodic:
            continue
        lo, hi = float(ax[0]), float(ax[-1])
        tol = 1e-6 * max(hi - lo, 1.0)
        c = pts[:, d]
        out |= ~((c >= lo - tol) & (c <= hi + tol))  # NaN is outside
    return out


def in_body(points: np.ndarray, wake: Wake) -> np.ndarray:
    """(n,) bool: points (n, >= dim) inside the body's wall, as
    kernels.field.GridField.in_body tests them (False everywhere without a body)."""
    from ..wake import wall

    pts = np.asarray(points, np.float32)
    distance = wall.wall_distance(wake)
    if distance is None or len(pts) == 0:
        return np.zeros(len(pts), bool)
    return wall.interpolate(distance, wake.axes, pts[:, : wake.dim], wake.span_periodic) < 0.0


def _box_text(wake: Wake) -> str:
    parts = [f"{'xyz'[d]} in [{float(ax[0]):g}, {float(ax[-1]):g}]"
             for d, ax in enumerate(wake.axes) if not (d == 2 and wake.span_periodic)]
    return ", ".join(parts)


def _point_text(p) -> str:
    return "[" + ", ".join(f"{float(c):g}" for c in p) + "]"


def check_in_wake(cfg: ScenarioConfig, starts: np.ndarray, targets: np.ndarray,
                  wake: Wake) -> None:
    """Refuse, in one sentence naming the first offending row, a start or target of a
    `list` or `wake_crossing` config outside the wake's box or inside the body (the
    swimmer would end at once, or never arrive), and a reach grid's anchor there. A reach
    grid's own nodes may lie in the body: those swimmers end as "hit the body" at release
    (or, as targets, are never reached), which is what their map shows."""
    dim = wake.dim
    if cfg.kind == "reach_grid":
        fixed = targets if cfg.mode == "to_target" else starts
        a = fixed[:1, :dim]
        if len(a) and (outside_box(a, wake)[0] or in_body(a, wake)[0]):
            where = ("outside the wake's box (" + _box_text(wake) + ")"
                     if outside_box(a, wake)[0] else "inside the body")
            raise ConfigError(f"scenarios.anchor = {_point_text(cfg.anchor)} lies {where}; "
                              "move it into the flow")
        return
    for which, pts in (("starts", starts), ("targets", targets)):
        pts = np.asarray(pts)[:, :dim]
        bad_box, bad_body = outside_box(pts, wake), in_body(pts, wake)
        bad = np.flatnonzero(bad_box | bad_body)
        if bad.size == 0:
            continue
        i = int(bad[0])
        where = ("outside the wake's box (" + _box_text(wake) + ")" if bad_box[i]
                 else "inside the body")
        if cfg.kind == "list":
            raise ConfigError(f"scenarios.{which}[{i}] = {_point_text(pts[i])} lies {where}; "
                              "every start and target must lie in the flow")
        own = "start_y" if which == "starts" else "target_y"
        keys = [f"scenarios.{k}" for k in ["x_range", own] + (["z_range"] if dim == 3 else [])]
        keys = ", ".join(keys[:-1]) + " and " + keys[-1]
        raise ConfigError(f"{keys} put the {which[:-1]} of pair {i} at "
                          f"{_point_text(pts[i])}, {where}; keep the ranges inside the flow")
