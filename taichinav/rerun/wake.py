"""The wake in a recording: omega_z on the slice (an image in D, and the 3D view's mesh) and,
in 3D, the Q-criterion iso-surfaces, at a cadence and within a mesh budget."""

from __future__ import annotations

import numpy as np

from .geometry import POSITION, SLICE_XY, colormap, q_entity
from .writer import Writer


def log_positions(rec, parent: str, images: list, draw_order: float = -9.0):
    """The hover position images (:func:`.geometry.position_images`) under parent/POSITION:
    static, fully transparent (opacity 0: they change nothing in the picture), just above the
    picture's image so that hovering it reports x and y in D beside its pixel."""
    import rerun as rr

    for axis, img, tf in images:
        entity = f"{parent}/{POSITION}/{axis}"
        rec.log(entity, rr.Transform3D(**tf), static=True)
        rec.log(entity, rr.Image(img, color_model="L", opacity=0.0, draw_order=draw_order),
                static=True)


class WakeFrames:
    """Vorticity frames and Q meshes of the writer's wake, on the writer's timelines."""

    def __init__(self, writer: Writer):
        self.w = writer
        self.opt = writer.opt
        self.vortical = None
        self.vmax = self.opt.vorticity_range
        self.frames_logged: set[int] = set()
        self.mesh_step = max(1, int(self.opt.mesh_step))
        self.mesh_bytes = 0
        self.mesh_frames = 0  # logged
        self._mesh_frames_seen = 0
        self._cache: dict[int, dict] = {}
        self._static_done = False

    @property
    def wake(self):
        return self.w.wake

    def _static(self):
        import rerun as rr

        sl = self.w.slice
        self.w.rec.log(f"{SLICE_XY}/vorticity", rr.Transform3D(**sl.transform()), static=True)
        # frames are JPEGs (EncodedImage): their draw order and filter are set once here
        self.w.rec.log(f"{SLICE_XY}/vorticity", rr.EncodedImage.from_fields(
            draw_order=-10, magnification_filter="linear"), static=True)
        log_positions(self.w.rec, SLICE_XY, sl.position_images())
        verts, tri = sl.mesh()
        self.w.rec.log("world/wake/vorticity",
                       rr.Mesh3D(vertex_positions=verts, triangle_indices=tri), static=True)
        self._static_done = True

    def _vortical(self):
        if self.vortical is None:
            from ..wake.vortical import Vortical

            self.vortical = Vortical(self.wake)
        return self.vortical

    def _fields(self, index: int, full: bool) -> dict:
        """omega_z on the slice (cached for every snapshot) and, with full=True, the whole
        snapshot's fields (only the latest one is kept: 3D fields are large)."""
        if index in self._cache and (not full or self._cache[index].get("full") is not None):
            return self._cache[index]
        k = self.w.slice.k
        if full:
            f = self._vortical().snapshot(index)
            oz = f["omega_z"] if self.w.dim == 2 else f["omega_z"][:, :, k]
        else:
            f = None
            oz = self._vortical().omega_z_plane(index, k)
        if self.wake.solid is not None:
            solid = self.wake.solid if self.w.dim == 2 else self.wake.solid[:, :, k]
            oz = np.where(solid != 0, 0.0, oz).astype(np.float32)
        for v in self._cache.values():
            v["full"] = None
        if len(self._cache) >= 1024:  # long non-periodic wakes: keep the cache bounded
            self._cache.pop(next(iter(self._cache)))
        self._cache[index] = {"slice": np.ascontiguousarray(oz), "full": f if full else None}
        return self._cache[index]

    def log_until(self, t_lo: float, t_hi: float):
        """Vorticity frames (and Q meshes in 3D) at every cadence wake time in [t_lo, t_hi]."""
        if self.wake is None or not self.opt.wake or self.w.slice is None:
            return
        import rerun as rr

        if not self._static_done:
            self._static()
        rec = self.w.rec
        opt = self.opt
        every = opt.wake_every
        n_frames = int(np.floor((t_hi - t_lo) / every + 1e-9)) + 1
        if n_frames > opt.max_wake_frames:
            every *= int(np.ceil(n_frames / opt.max_wake_frames))
            n_frames = int(np.floor((t_hi - t_lo) / every + 1e-9)) + 1
        mesh_ratio = max(1, int(np.rint(opt.mesh_every / every)))
        if n_frames / mesh_ratio > opt.max_mesh_frames:
            mesh_ratio *= int(np.ceil(n_frames / mesh_ratio / opt.max_mesh_frames))
        n_mesh = (n_frames + mesh_ratio - 1) // mesh_ratio
        budget = opt.mesh_budget_mb * 1e6
        sl = self.w.slice
        for f in range(n_frames):
            if f in self.frames_logged:
                continue
            self.frames_logged.add(f)
            t = t_lo + f * every
            index = self._vortical().snapshot_index(t)
            want_mesh = self.w.dim == 3 and f % mesh_ratio == 0
            fields = self._fields(index, full=want_mesh)
            oz = fields["slice"]
            if self.vmax is None:
                self.vmax = float(np.percentile(np.abs(oz), 99.5)) or 1.0
            self.w.set_time(t)
            rec.log(f"{SLICE_XY}/vorticity",
                    rr.Image(sl.image(oz, self.vmax)).compress(90))
            rec.log("world/wake/vorticity",
                    rr.Mesh3D.from_fields(vertex_colors=sl.mesh_colors(oz, self.vmax)))
            if want_mesh:
                self._log_meshes(fields["full"], (budget - self.mesh_bytes)
                                 / max(1, n_mesh - self._mesh_frames_seen))
                self._mesh_frames_seen += 1

    def _log_meshes(self, fields: dict, allowance: float):
        """Q iso-surfaces of one snapshot, within `allowance` bytes (see mesh_budget_mb)."""
        import rerun as rr

        from ..wake.vortical import q_surfaces

        while True:
            surfs = q_surfaces(fields, self.wake, levels=self.opt.q_levels, step=self.mesh_step)
            # position (12 B) and colour (4 B) per vertex, 3 indices (12 B) per triangle
            nbytes = sum(16 * len(s.vertices) + 12 * s.n_triangles for s in surfs.values())
            if nbytes <= allowance or self.mesh_step >= 4:
                break
            self.mesh_step += 1
        if nbytes > allowance:
            return
        for level, s in surfs.items():
            self.w.rec.log(q_entity(level), rr.Mesh3D(
                vertex_positions=s.vertices, triangle_indices=s.triangles,
                vertex_colors=colormap(s.values, self.vmax)))
        self.mesh_bytes += nbytes
        self.mesh_frames += 1
