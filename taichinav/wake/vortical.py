"""Vortical structures of a wake: vorticity, Q-criterion and Q iso-surfaces.

The derivatives run in Taichi (:mod:`taichinav.kernels.vortical`, compiled once per grid); the
iso-surfaces are extracted on the host by scikit-image's marching cubes (Lewiner), in wake
coordinates (D). This module is host code: it never calls ``ti.init`` itself (see
:func:`taichinav.backend.runtime.require_init`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .file import Wake


@dataclass
class Surface:
    """A triangle mesh in wake coordinates.

    Attributes
    ----------
    vertices : (n_vertices, 3) float32, D
    triangles : (n_triangles, 3) uint32, indices into vertices
    values : (n_vertices,) float32 or None, a field sampled at the vertices (e.g. omega_z)
    """

    vertices: np.ndarray
    triangles: np.ndarray
    values: np.ndarray | None = None

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    def area(self) -> float:
        """Total area, D^2."""
        if self.n_triangles == 0:
            return 0.0
        p = self.vertices[self.triangles].astype(np.float64)
        return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]),
                                          axis=1).sum())


class Vortical:
    """Vorticity and Q of a wake's snapshots, computed on the device.

    Parameters
    ----------
    wake : Wake
        Its velocity must be loaded (``read_wake(..., load_velocity=True)``), or be any
        object whose ``[i]`` gives snapshot i (e.g. :class:`taichinav.rerun.LazySnapshots`).
    """

    def __init__(self, wake: Wake):
        from ..backend import runtime
        from ..kernels.vortical import VorticalKernels

        runtime.require_init()
        v = wake.velocity
        strides = getattr(v, "strides", None)  # read_wake(load_velocity=False) placeholder
        placeholder = strides is not None and v.size > 1 and all(st == 0 for st in strides)
        if v.shape[0] == 0 or v.ndim != wake.dim + 2 or placeholder:
            raise ValueError("Vortical needs a wake with its velocity loaded")
        self.wake = wake
        self.dim = wake.dim
        self.grid_shape = tuple(len(a) for a in wake.axes)
        self.kernels = VorticalKernels(self.dim, self.grid_shape, wake.spacing,
                                       span_periodic=wake.span_periodic)

    def snapshot(self, index: int) -> dict:
        """omega and Q of snapshot `index`.

        Returns
        -------
        dict with
            "omega" : (nx, ny[, nz], 3) float32, U/D (2D: only [..., 2] is non-zero)
            "omega_z" : (nx, ny[, nz]) float32, U/D
            "q" : (nx, ny[, nz]) float32, (U/D)^2
        """
        return self.of_velocity(np.asarray(self.wake.velocity[index]))

    def of_velocity(self, velocity: np.ndarray) -> dict:
        """omega and Q of one (nx, ny[, nz], dim) velocity array on this wake's grid."""
        if tuple(velocity.shape) != (*self.grid_shape, self.dim):
            raise ValueError(f"velocity has shape {velocity.shape}, expected "
                             f"{(*self.grid_shape, self.dim)}")
        k = self.kernels
        k.load(velocity)
        k.compute()
        omega = k.omega.to_numpy()
        return {"omega": omega, "omega_z": omega[..., 2].copy(), "q": k.q.to_numpy()}

    def omega_z_plane(self, index: int, k: int = 0) -> np.ndarray:
        """omega_z of snapshot `index` on the z-plane of node k (2D: the whole grid).

        Returns (nx, ny) float32, U/D. Much cheaper than :meth:`snapshot` in 3D: only the
        plane is differentiated and copied back.
        """
        kern = self.kernels
        kern.load(np.asarray(self.wake.velocity[index]))
        kern.compute_plane(int(k))
        return kern.omega_z_plane.to_numpy()

    def snapshot_index(self, t: float) -> int:
        """Index of the snapshot nearest to wake time t, D/U (wrapped for periodic wakes)."""
        w = self.wake
        if len(w.t) == 1:
            return 0
        tt = t - w.t[0]
        if w.time_periodic:
            tt = tt % w.period
            i = int(np.rint(tt / w.dt))
            return 0 if i >= len(w.t) else i
        return int(np.clip(round(tt / w.dt), 0, len(w.t) - 1))


def isosurface(values: np.ndarray, level: float, origin, spacing, step: int = 1,
               color_field: np.ndarray | None = None, wrap_z: bool = False) -> Surface:
    """The level set {values = level} of a 3D grid field, by marching cubes.

    Parameters
    ----------
    values : (nx, ny, nz) float array on a uniform grid
    level : iso value
    origin, spacing : (3,) first node and node spacing, D
    step : marching-cubes step size in nodes (>1 gives a coarser, smaller mesh)
    color_field : (nx, ny, nz) array sampled trilinearly at the vertices (Surface.values)
    wrap_z : the z axis is periodic: node 0 is appended after node nz - 1, so surfaces close
        across the span instead of stopping one cell short of it.

    Returns
    -------
    Surface (empty when the level is not crossed)
    """
    from skimage.measure import marching_cubes

    values = np.asarray(values, dtype=np.float32)
    if color_field is not None:
        color_field = np.asarray(color_field, dtype=np.float32)
    if wrap_z:
        values = np.concatenate([values, values[:, :, :1]], axis=2)
        if color_field is not None:
            color_field = np.concatenate([color_field, color_field[:, :, :1]], axis=2)
    empty = Surface(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32),
                    None if color_field is None else np.zeros(0, np.float32))
    if not (values.min() < level < values.max()):
        return empty
    verts, faces, _, _ = marching_cubes(values, level=level, step_size=max(1, int(step)),
                                        allow_degenerate=False)
    if len(faces) == 0:
        return empty
    sampled = None
    if color_field is not None:
        from scipy.ndimage import map_coordinates

        sampled = map_coordinates(color_field, verts.T, order=1, mode="nearest")
        sampled = sampled.astype(np.float32)
    xyz = (np.asarray(origin, np.float64) + verts * np.asarray(spacing, np.float64))
    return Surface(xyz.astype(np.float32), faces.astype(np.uint32), sampled)


def q_surfaces(fields: dict, wake: Wake, levels=(0.5, 0.1), step: int = 1) -> dict:
    """Q iso-surfaces of one 3D snapshot, coloured by spanwise vorticity.

    Parameters
    ----------
    fields : the dict of :meth:`Vortical.snapshot` ("q", "omega_z")
    levels : Q values, (U/D)^2; the paper draws Q = 0.5 and Q = 0.1
    step : marching-cubes step in grid nodes

    Q is set below every level at the wake's solid nodes, so no surface is drawn inside the
    body.

    Returns
    -------
    dict level -> Surface (values = omega_z at the vertices, U/D)
    """
    if wake.dim != 3:
        raise ValueError("Q iso-surfaces need a 3D wake")
    origin = [a[0] for a in wake.axes]
    q = fields["q"]
    if wake.solid is not None and np.any(wake.solid):
        # no structures inside the body (differences across its edge are not flow)
        q = np.where(wake.solid != 0, min(float(q.min()), -1.0), q)
    return {float(lv): isosurface(q, lv, origin, wake.spacing, step=step,
                                  color_field=fields["omega_z"], wrap_z=wake.span_periodic)
            for lv in levels}
