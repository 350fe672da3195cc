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
# grid steps outside the wall where a ghost node's image lies (no_slip_ghosts): beyond the
# reach of every cell that touches a solid node, sqrt(3) steps in 3D
NO_SLIP_REACH = 2.0
NO_SLIP_WEIGHT = 0.01  # how strongly a ghost is held near that profile (no_slip_ghosts)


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
    value = np.zeros(len(points))
    for idx, w in _stencil(axes, points, distance.ndim, span_periodic):
        value += w * distance[idx]
    return value


def no_slip_ghosts(wake, reach: float = NO_SLIP_REACH, weight: float = NO_SLIP_WEIGHT):
    """A copy of the wake whose solid nodes next to the wall hold ghost velocities, so that
    the velocity interpolated between them and the fluid vanishes on the wall (no slip), as
    ghost-cell immersed-boundary methods do.

    A wake stores 0 at its solid nodes, so the velocity interpolated on the wall is a share
    of the nearest fluid nodes' (up to half): the field slips there, and a swimmer crawling
    along the wall rides on that slip (docs/reachability.md). Here the solid nodes within a
    cell of the wall (wall distance > -sqrt(dim) h), the ghosts, take the values that make
    the interpolated velocity 0 on the wall, in least squares, at the foot of every ghost's
    and every near fluid node's normal on it; each ghost is held, with `weight`, near the
    linear profile through the wall from its image point `reach` grid steps outside (every
    corner of that point's cell is fluid), which keeps the system well posed. The same
    linear map serves every snapshot and component. The fluid nodes are not touched; the
    copy has no path (it is not the file's wake). Returns the wake itself where it has no
    body (or no solid node near its wall)."""
    import dataclasses

    dist = wall_distance(wake)
    if dist is None:
        return wake
    axes = wake.axes
    dim = dist.ndim
    h = float(np.min(np.asarray(wake.spacing, float)[:dim]))
    near = np.sqrt(dim) * h
    ghost = (dist < 0) & (dist > -near)
    if not ghost.any():  # a body thinner than a cell: nothing to fill
        return wake
    grad = np.gradient(dist.astype(np.float64), *[np.asarray(a, float) for a in axes])
    unit = np.stack(grad, -1)
    unit /= np.maximum(np.linalg.norm(unit, axis=-1, keepdims=True), 1e-12)
    gnodes = np.argwhere(ghost)
    n_g = len(gnodes)
    number = np.full(dist.shape, -1, np.int64)
    number[tuple(gnodes.T)] = np.arange(n_g)
    coords = [np.asarray(a, float) for a in axes]

    def feet(nodes):
        """The foot on the wall of each node's normal."""
        x = np.stack([coords[d][nodes[:, d]] for d in range(dim)], 1)
        return x - dist[tuple(nodes.T)][:, None] * unit[tuple(nodes.T)]

    fluid = np.argwhere((dist >= 0) & (dist < near))
    wall_pts = np.concatenate([feet(gnodes), feet(fluid)])
    # rows: sum over corners w * v = 0 at each wall point; ghost corners are the unknowns,
    # fluid corners known (their flat index), deep solid corners 0
    a_ghost = np.zeros((len(wall_pts), n_g))
    known_rows, known_idx, known_w = [], [], []
    rows = np.arange(len(wall_pts))
    for idx, w in _stencil(axes, wall_pts, dim, wake.span_periodic):
        g = number[idx]
        is_ghost = g >= 0
        np.add.at(a_ghost, (rows[is_ghost], g[is_ghost]), w[is_ghost])
        fl = dist[idx] >= 0
        known_rows.append(rows[fl])
        known_idx.append(np.ravel_multi_index(tuple(i[fl] for i in idx), dist.shape))
        known_w.append(w[fl])
    known_rows, known_idx, known_w = map(np.concatenate, (known_rows, known_idx, known_w))
    # the image points' linear profile: v_lin = -(depth / out) v(image)
    depth = -dist[ghost].astype(np.float64)
    out = reach * h
    image = feet(gnodes) + out * unit[ghost]
    velocity = np.array(wake.velocity)  # (nt, *grid, dim): a copy, the wake's own untouched
    flat = velocity.reshape(velocity.shape[0], -1, velocity.shape[-1])
    known = np.zeros((velocity.shape[0], len(wall_pts), velocity.shape[-1]))
    np.add.at(known, (slice(None), known_rows), known_w[None, :, None]
              * flat[:, known_idx].astype(np.float64))
    at_image = np.zeros((velocity.shape[0], n_g, velocity.shape[-1]))
    for idx, w in _stencil(axes, image, dim, wake.span_periodic):
        at_image += w[None, :, None] * velocity[(slice(None),) + idx]
    linear = -(depth / out)[None, :, None] * at_image
    # per snapshot and component: (A^T A + weight I) v = -A^T known + weight v_lin, one
    # solve for all of them
    rhs = -np.matmul(a_ghost.T, known) + weight * linear  # (nt, n_g, dim)
    nt, nc = rhs.shape[0], rhs.shape[2]
    values = np.linalg.solve(a_ghost.T @ a_ghost + weight * np.eye(n_g),
                             rhs.transpose(1, 0, 2).reshape(n_g, nt * nc))
    velocity[(slice(None),) + tuple(gnodes.T)] = (
        values.reshape(n_g, nt, nc).transpose(1, 0, 2).astype(velocity.dtype))
    return dataclasses.replace(wake, velocity=velocity, path=None)


def _stencil(axes, points, dim: int, span_periodic: bool = False):
    """The bi/trilinear stencil of (n, dim) points on the grid `axes`, as the plant's
    (kernels.field.GridField): a list of (index tuple, (n,) weights), one per cell corner;
    points outside the grid take its edge, a periodic span wraps."""
    pts = np.asarray(points, np.float32).astype(np.float64)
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
    out = []
    for corner in np.ndindex(*([2] * dim)):
        w = np.ones(len(pts))
        idx = []
        for d, c in enumerate(corner):
            w *= frac[d] if c else 1.0 - frac[d]
            idx.append(base[d][c])
        out.append((tuple(idx), w))
    return out
