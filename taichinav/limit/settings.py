"""How the time-optimal limit is solved and how sure it is: the solver's settings, their
fixed constants, the error check's companion solve and the stated error of a T*."""

from __future__ import annotations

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
        T*'s error as the difference (t_star_error, below)
    tolerance : D/U; a T* whose stated error is larger is reported as not converged
    certify : back every reached target of a forward map with a flown optimal path
        (taichinav.limit.certificates)
    forward : how a 2D map from a start is solved: "level_set" (the grid, above) or "front"
        (taichinav.limit.front: the reached set's boundary tracked as a curve of extremals,
        FRONT_SPACING success radii / refine apart, stepped by FRONT_CFL such gaps at the
        fastest speed; no grid to lose a filament). 3D maps and the backward time to go
        always use the level set.
    wall_check : a front's error also covers how T* depends on the body's size: the same
        front (wall_companion) with its wall WALL_SHIFTS grid steps out and in, each T*'s
        error widened to its differences from both (2D fronts with an error check). The
        front and the swimmers share one wall (taichinav.wake.wall), but paths that crawl
        along it ride a boundary layer thinner than the wake's grid step: what they reach
        is not settled by the wake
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
    wall_check: bool = True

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
        if self.forward == "front":  # a front has no grid: any step of halves will do
            if not (self.refine >= 0.5 and float(2 * self.refine).is_integer()):
                raise ValueError(f"limit refine of a front must be a positive multiple of "
                                 f"0.5, got {self.refine}")
        elif not (self.refine == 0.5 or (float(self.refine).is_integer()
                                         and self.refine >= 1)):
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
                   error_check=False, certify=False, wall_check=False)


def wall_companion(settings: LimitSettings) -> LimitSettings:
    """The settings of a wall check's solves (wall_check): the map's own resolution (a
    coarser front walled near the solid nodes loses its wall points), no checks of their
    own, no certificates."""
    from dataclasses import replace

    return replace(settings, error_check=False, certify=False, wall_check=False)


# The wall check's fronts: the body's wall this many of the wake's grid steps out (a larger
# body) and in (docs/reachability.md, the wall).
WALL_SHIFTS = (0.25, -0.25)


def wall_offsets(field) -> tuple:
    """The wall check's offsets of the front's wall (D) on this field: WALL_SHIFTS steps."""
    return tuple(s * float(field.spacing[0]) for s in WALL_SHIFTS)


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
# aiming at the path's next point, guarded off the body (limit.flights.fly). 7: the
# front's layers just behind another sheet refined coarsely (limit.front_upkeep.COARSE).
# 8: a front's error covers its wall (LimitSettings.wall_check). 9: the front and the
# swimmers share one wall below the grid step (taichinav.wake.wall), the check moves it.
# 10: a certificate's flight slides along the wall where its path does (limit.flights).
# 11: a flight that lags its path aims at the point after its nearest (limit.flights).
SOLVER_REVISION = 11


def error_margin(spacing, bounds, t: float = 0.0) -> float:
    """The solver's stated error on an arrival time t (D/U): the time the slowest axis takes
    to cross two grid cells, 2 max(h) / min(eta), plus 10% of t. The second part covers the
    backward time to go, which smears the jumps it has where the swimmer cannot out-run the
    flow and so drifts above the forward solve and the time-optimal feedback (by up to 5% on
    the analytic street at 0.05 D, tests/test_time_optimal.py, tests/test_hj.py). A target is
    certified unreachable only when T* exceeds max_time by more than its margin."""
    return 2.0 * max(spacing) / min(bounds) + RELATIVE_ERROR * t
