"""Cell kinds of the lattice (host side): fluid, solid, boundary-adjacent, inlet; and the
wrap of an index one step past the end of a periodic axis (every stepper's)."""

import numpy as np
import taichi as ti

FLUID, SOLID, EDGE, INLET = 0, 1, 2, 3


@ti.func
def wrapped(s, n, step: ti.template()):
    """Index s, reached by a static step of -1, 0 or +1 along a periodic axis of n cells,
    brought back onto [0, n)."""
    r = s
    if ti.static(step > 0):
        r = ti.select(s >= n, s - n, s)
    elif ti.static(step < 0):
        r = ti.select(s < 0, s + n, s)
    return r


def cell_flags(cfg, lat, shape) -> tuple[np.ndarray, np.ndarray]:
    """(flags (nx, ny[, nz]) uint8, solid (nx, ny) uint8) of a SolverConfig on its lattice.

    EDGE marks a fluid cell with a solid neighbour (2D footprint: the cylinder is z-invariant)
    or on a non-periodic boundary: the step gathers those through the boundary rules.
    """
    nx, ny = shape[0], shape[1]
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    solid = np.zeros((nx, ny), dtype=bool)
    if cfg.cylinder is not None:
        cx, cy, r = cfg.cylinder
        solid = (ii - cx) ** 2 + (jj - cy) ** 2 < r * r
    flag = np.full((nx, ny), FLUID, dtype=np.uint8)
    near = np.zeros_like(solid)
    for c in lat.c:
        near |= np.roll(np.roll(solid, -c[0], 0), -c[1], 1)
    flag[near & ~solid] = EDGE
    if cfg.x_boundary != "periodic":
        flag[-1, :] = EDGE
    if cfg.y_boundary != "periodic":
        flag[:, 0] = EDGE
        flag[:, -1] = EDGE
    if cfg.x_boundary == "inflow":
        flag[0, :] = INLET
    flag[solid] = SOLID
    if lat.d == 3:
        flag = np.repeat(flag[:, :, None], shape[2], axis=2)
    return flag, solid.astype(np.uint8)
