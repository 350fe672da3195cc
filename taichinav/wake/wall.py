"""The body's wall below the grid step: a signed distance to its surface at every node.

The swimmers' plant (kernels.field.GridField.in_body) and the time-optimal front
(kernels.front) both read the same wall from it: the zero contour of its bi/trilinear
interpolant. Where the body is known exactly (the cylinder of taichinav's own wakes, or a
``wall_distance`` dataset in the file) that contour lies within O(h^2 / D) of the true
surface; a wake with only a solid mask gets the staircase's midline, half a grid step from
its solid nodes.
"""

from __future__ import annotations

import numpy as np

CYLINDER_RADIUS = 0.5  # D: taichinav's wakes put a cylinder of diameter 1 at the origin


def wall_source(wake) -> str:
    """Where wall_distance takes the body's wall from, in words (for ``wake info``)."""
    return _resolve(wake)[1]


def wall_distance(wake) -> np.ndarray | None:
    """(nx, ny[, nz]) float32, D: the signed distance from each node to the body's surface,
    positive in the fluid; None for a wake without a body. The wake's own ``wall_distance``
    where it has one; else the unit cylinder at the origin where its solid mask is exactly
    that cylinder's nodes; else the distance from the solid mask (staircase_distance)."""
    return _resolve(wake)[0]


def _resolve(wake):
    """(wall distance or None, where it comes from in words)."""
    if getattr(wake, "wall_distance", None) is not None:
        return np.asarray(wake.wall_distance, np.float32), "the file's wall_distance"
    if wake.solid is None or not np.any(wake.solid):
        return None, "no body"
    solid = np.asarray(wake.solid) != 0
    radial = cylinder_distance(wake.axes)
    if np.array_equal(radial < 0.0, solid):
        return radial, "the cylinder of diameter 1 D at the origin (exact below the grid step)"
    return (staircase_distance(solid, wake.spacing),
            "the solid mask's staircase (half a grid step from its solid nodes)")


def cylinder_distance(axes, radius: float = CYLINDER_RADIUS) -> np.ndarray:
    """Signed distance to a cylinder of `radius` along z at the origin, on the grid `axes`."""
    x, y = np.meshgrid(np.asarray(axes[0], float), np.asarray(axes[1], float), indexing="ij")
    r = np.hypot(x, y) - radius
    if len(axes) == 3:
        r = np.broadcast_to(r[:, :, None], r.shape + (len(axes[2]),))
    return np.ascontiguousarray(r, np.float32)


def staircase_distance(solid: np.ndarray, spacing) -> np.ndarray:
    """Signed distance from a node mask (nonzero inside) with the wall halfway between solid
    and fluid nodes: each node's Euclidean distance to the nearest node of the other kind,
    less half a grid step, negative inside."""
    from scipy.ndimage import distance_transform_edt

    solid = np.asarray(solid) != 0
    h = np.asarray(spacing, float)[: solid.ndim]
    half = 0.5 * float(h.min())
    out = distance_transform_edt(~solid, sampling=h) - half
    inside = distance_transform_edt(solid, sampling=h) - half
    out[solid] = -inside[solid]
    return np.ascontiguousarray(out, np.float32)


def interpolate(distance: np.ndarray, axes, points: np.ndarray,
                span_periodic: bool = False) -> np.ndarray:
    """The wall distance at (n, dim) points, interpolated bi/trilinearly as the plant does
    (kernels.field.GridField.wall_distance); points outside the grid take its edge."""
    pts = np.asarray(points, np.float32).astype(np.float64)
    dim = distance.ndim
    base, frac = [], []
    for d in range(dim):
        ax = np.asarray(axes[d], float)
        h = ax[1] - ax[0]
        s = (np.nan_to_num(pts[:, d]) - ax[0]) / h
        n = len(ax)
        if d == 2 and span_periodic:
            i = np.floor(s).astype(np.int64)
            frac.append(s - i)
            base.append((i % n, (i + 1) % n))
        else:
            s = np.clip(s, 0.0, n - 1.0)
            i = np.minimum(np.floor(s).astype(np.int64), n - 2)
            frac.append(s - i)
            base.append((i, i + 1))
    value = np.zeros(len(pts))
    for corner in np.ndindex(*([2] * dim)):
        w = np.ones(len(pts))
        idx = []
        for d, c in enumerate(corner):
            w *= frac[d] if c else 1.0 - frac[d]
            idx.append(base[d][c])
        value += w * distance[tuple(idx)]
    return value
