"""Where things go in a recording: entity names, timelines, colours, and wake -> slice geometry.

Pure numpy: nothing here logs. Lengths in D, times in D/U.
"""

from __future__ import annotations

import numpy as np

from ..navigation.results import (
    CERTIFIED_UNREACHABLE,
    HIT_BODY,
    LEFT_FIELD,
    REACHED,
    RUNNING,
    STATUS_NAMES,
    TIMED_OUT,
    Results,
)
from ..wake.file import Wake

#: Timelines, both durations in D/U (the viewer prints a duration as seconds: read "s" as D/U).
#: TIMELINE, the one a recording opens on, is the time since the first release.
TIMELINE = "time_since_release"
WAKE_TIMELINE = "wake_time"
TIMELINES = (TIMELINE, WAKE_TIMELINE)
#: a sequence timeline beside them: plant steps (swimmer.dt) since the first release, rounded
#: to the nearest step (a later phase's release is a fraction of the shedding period later)
STEP_TIMELINE = "plant_step"
APPLICATION_ID = "taichinav"

#: RGBA per status (the annotation context's class ids are the statuses): they read on the
#: blue-white-red vorticity and on the viewer's light and dark backgrounds.
STATUS_COLORS = {
    RUNNING: (40, 40, 40, 255),
    REACHED: (0, 175, 80, 255),
    TIMED_OUT: (255, 150, 0, 255),
    LEFT_FIELD: (150, 70, 210, 255),
    HIT_BODY: (130, 80, 30, 255),
    CERTIFIED_UNREACHABLE: (140, 140, 140, 255),
}
#: the names the legend and the annotation context give the statuses
STATUS_LABELS = {**STATUS_NAMES, RUNNING: "navigating"}
TARGET_COLOR = (170, 120, 0, 255)
START_COLOR = (165, 165, 165, 255)
BODY_COLOR = (150, 150, 150, 255)
#: trails are the status colour this much lighter (mixed with white: the viewer draws lines
#: opaque, so a pale colour is what keeps hundreds of them from hiding the flow)
TRAIL_LIGHTEN = 0.6
#: success-radius rings and wire spheres are drawn only for at most this many targets
MAX_TARGET_RINGS = 12

#: the slice's 2D space: SLICE (the view's origin) holds a y flip so that y points up on screen,
#: and everything under SLICE_XY is in wake coordinates (D)
SLICE = "slice"
SLICE_XY = "slice/xy"


#: point and line sizes in UI points (negative radii in Rerun): they stay readable at any zoom
SWIMMER_RADIUS, START_RADIUS, TRAIL_RADIUS, RING_RADIUS = -2.5, -1.5, -0.6, -0.75


def swimmer_radius(n_drawn: int) -> float:
    """Point radius (UI points) for n drawn swimmers: smaller dots for larger swarms, so that
    thousands of them leave the flow visible between them."""
    return float(np.interp(np.log10(max(n_drawn, 1)), [2.5, 4.0], [SWIMMER_RADIUS, -1.0]))


#: targets are small rings (D) in the slice, small points in 3D
TARGET_RING, TARGET_RADIUS = 0.06, -2.0


def trail_colors(status: np.ndarray) -> np.ndarray:
    """(n,) statuses -> (n, 4) uint8 RGBA trail colours (the status colours, lightened)."""
    lut = np.zeros((256, 4), np.uint8)
    for s, c in STATUS_COLORS.items():
        lut[s] = (*np.round(np.array(c[:3]) * (1 - TRAIL_LIGHTEN) + 255 * TRAIL_LIGHTEN), 255)
    return lut[np.asarray(status, np.uint8)]


def group_name(k: int) -> str:
    return f"phase_{k}"


def q_entity(level: float) -> str:
    return "world/wake/q_" + f"{level:g}".replace(".", "_")


def release_groups(release_time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique release times (sorted) and each row's index into them."""
    key = np.round(np.asarray(release_time, np.float64) * 1e6).astype(np.int64)
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return np.asarray(release_time, np.float64)[first], inverse.reshape(-1)


def pad3(p: np.ndarray) -> np.ndarray:
    """(..., 2 or 3) -> (..., 3) float32 (2D points go to the z = 0 plane)."""
    p = np.asarray(p, np.float32)
    if p.shape[-1] == 3:
        return p
    return np.concatenate([p, np.zeros(p.shape[:-1] + (1,), np.float32)], axis=-1)


def end_index(trajectory: np.ndarray) -> np.ndarray:
    """(N,) index of the last finite saved sample of each trajectory (-1: none)."""
    finite = np.all(np.isfinite(trajectory), axis=-1)
    n_saved = finite.shape[1]
    last = n_saved - 1 - np.argmax(finite[:, ::-1], axis=1)
    return np.where(finite.any(axis=1), last, -1)


def selected_rows(res: Results, max_swimmers: int) -> np.ndarray:
    """Results rows that are drawn: computed rows, evenly strided down to max_swimmers."""
    done = np.flatnonzero(res.status != RUNNING)
    return done[strided(len(done), max_swimmers)]


def strided(n: int, k: int) -> np.ndarray:
    """min(n, k) indices spread evenly over range(n)."""
    if n <= k:
        return np.arange(n)
    return np.linspace(0, n - 1, k).round().astype(np.int64)


# ColorBrewer's 11-class RdBu, reversed (negative blue, positive red), as anchors of a LUT
_DIVERGING = np.array([(5, 48, 97), (33, 102, 172), (67, 147, 195), (146, 197, 222),
                       (209, 229, 240), (247, 247, 247), (253, 219, 199), (244, 165, 130),
                       (214, 96, 77), (178, 24, 43), (103, 0, 31)], np.float64)
_LUT = np.stack([np.interp(np.linspace(0, 10, 256), np.arange(11), _DIVERGING[:, c])
                 for c in range(3)], 1).round().astype(np.uint8)


def colormap(values: np.ndarray, vmax: float) -> np.ndarray:
    """Diverging blue-white-red RGB uint8 colours for values in [-vmax, vmax]."""
    idx = np.clip((np.asarray(values) / max(vmax, 1e-12) * 0.5 + 0.5) * 255, 0, 255)
    return _LUT[idx.astype(np.int32)]


def navigation_region(points: np.ndarray, margin: float = 1.0,
                      body: bool = True) -> tuple[tuple[float, float], tuple[float, float]]:
    """(x range, y range), D: the box around `points` (n, >=2) and the cylinder, plus margin."""
    p = np.asarray(points, np.float64)[:, :2]
    p = p[np.all(np.isfinite(p), axis=1)]
    lo = p.min(0) if len(p) else np.array([-1.0, -1.0])
    hi = p.max(0) if len(p) else np.array([1.0, 1.0])
    if body:
        lo, hi = np.minimum(lo, -0.5), np.maximum(hi, 0.5)
    return ((float(lo[0] - margin), float(hi[0] + margin)),
            (float(lo[1] - margin), float(hi[1] + margin)))


def _upsample(values: np.ndarray, axis: int, factor: int) -> np.ndarray:
    """Linear interpolation of node values onto `factor` pixels per node along an axis
    (pixel centres at (i + 0.5) / factor - 0.5 in node units, clamped at the ends)."""
    if factor == 1:
        return values
    n = values.shape[axis]
    at = np.clip((np.arange(n * factor) + 0.5) / factor - 0.5, 0, n - 1)
    lo = np.floor(at).astype(np.int64)
    hi = np.minimum(lo + 1, n - 1)
    w = (at - lo).reshape([-1 if a == axis else 1 for a in range(values.ndim)])
    return np.take(values, lo, axis) * (1 - w) + np.take(values, hi, axis) * w


class SliceGeometry:
    """A z-slice of a wake: its omega_z image placed in D, and the 3D mesh of the slice.

    The image has `upsample` pixels per wake node along each axis (linear interpolation, so
    that a coarse wake does not draw as blocks; the viewer draws images with nearest
    neighbours): pixel (u, v) covers x0 - dx/2 + (u + 1/2) dx / upsample, and likewise in y,
    row 0 at the smallest y; :meth:`transform` maps pixels to D.
    """

    def __init__(self, wake: Wake, z: float, max_nodes: int, min_pixels: int = 480):
        self.x, self.y = wake.x, wake.y
        self.dx, self.dy = wake.spacing[0], wake.spacing[1]
        self.z = -0.02  # 2D: just below the swimmers' plane z = 0
        self.k = 0
        if wake.dim == 3:
            self.k = int(np.clip(round((z - wake.z[0]) / wake.spacing[2]), 0, len(wake.z) - 1))
            self.z = float(wake.z[self.k])
        self.stride = (max(1, int(np.ceil(len(self.x) / max_nodes))),
                       max(1, int(np.ceil(len(self.y) / max_nodes))))
        self.upsample = max(1, int(np.ceil(min_pixels / len(self.x))))

    def transform(self) -> dict:
        """Transform3D arguments that place the image's pixels in D."""
        f = self.upsample
        return {"translation": [float(self.x[0] - self.dx / 2), float(self.y[0] - self.dy / 2),
                                0.0],
                "scale": [float(self.dx / f), float(self.dy / f), 1.0]}

    def position_images(self) -> list:
        """The hover position images (:func:`position_images`) over this slice's pixels."""
        t = self.transform()
        f = self.upsample
        return position_images(t["translation"][0], t["translation"][1], t["scale"][0],
                               t["scale"][1], len(self.x) * f, len(self.y) * f)

    def image(self, omega_z_2d: np.ndarray, vmax: float) -> np.ndarray:
        """(nx, ny) omega_z -> (ny * f, nx * f, 3) uint8 image (f = upsample), row 0 at the
        smallest y."""
        v = np.asarray(omega_z_2d, np.float32)
        v = _upsample(_upsample(v, 0, self.upsample), 1, self.upsample)
        return np.ascontiguousarray(colormap(v.T, vmax))

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        sx, sy = self.stride
        xs, ys = self.x[::sx], self.y[::sy]
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        verts = np.stack([X, Y, np.full_like(X, self.z)], -1).reshape(-1, 3).astype(np.float32)
        nx, ny = len(xs), len(ys)
        i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
        a = (i * ny + j).ravel()
        tri = np.concatenate([np.stack([a, a + ny, a + ny + 1], 1),
                              np.stack([a, a + ny + 1, a + 1], 1)]).astype(np.uint32)
        return verts, tri

    def mesh_colors(self, omega_z_2d: np.ndarray, vmax: float) -> np.ndarray:
        sx, sy = self.stride
        return colormap(omega_z_2d[::sx, ::sy].reshape(-1), vmax)


#: hover reads positions from these: the viewer reports an image's pixel, not D, but it also
#: reports the value under the cursor of every image there, so two invisible one-pixel-thin
#: float images (a row of pixel-centre x, a column of pixel-centre y, stretched over the
#: slice) under POSITION/x and POSITION/y give the hovered position in D
POSITION = "position"


def position_images(x0: float, y0: float, sx: float, sy: float, nx: int, ny: int) -> list:
    """[(axis, (h, w) float32 image, Transform3D arguments)] of the two position images over
    an nx x ny pixel grid whose pixel (u, v) covers x0 + u sx ... x0 + (u + 1) sx (and so in
    y): "x" is one row of the pixel-centre x, "y" one column of the pixel-centre y, each
    stretched over the whole grid."""
    xs = (x0 + (np.arange(nx) + 0.5) * sx).astype(np.float32)[None, :]
    ys = (y0 + (np.arange(ny) + 0.5) * sy).astype(np.float32)[:, None]
    at = [float(x0), float(y0), 0.0]
    return [("x", xs, {"translation": at, "scale": [float(sx), float(sy * ny), 1.0]}),
            ("y", ys, {"translation": at, "scale": [float(sx * nx), float(sy), 1.0]})]


def grid_lines(x_range, y_range, step: float = 1.0) -> tuple[np.ndarray, list, list]:
    """Coordinate lines at whole multiples of `step` (D) over a box: (n, 2, 2) segments, and
    the (positions, labels) of their tick labels along the bottom and left edges."""
    (x0, x1), (y0, y1) = x_range, y_range
    xs = np.arange(np.ceil(x0 / step), np.floor(x1 / step) + 1) * step + 0.0  # no "-0"
    ys = np.arange(np.ceil(y0 / step), np.floor(y1 / step) + 1) * step + 0.0
    seg = [[[x, y0], [x, y1]] for x in xs] + [[[x0, y], [x1, y]] for y in ys]
    pos = [[x, y0] for x in xs] + [[x0, y] for y in ys]
    lab = [f"x={x:g}" for x in xs] + [f"y={y:g}" for y in ys]
    return np.asarray(seg, np.float32), pos, lab
