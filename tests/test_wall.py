"""The body's wall below the grid step (taichinav.wake.wall): the swimmers' plant, the host's
checks and the time-optimal front read one wall, the cylinder itself where it is known."""

import numpy as np
import pytest
from taichinav.kernels.front import FrontKernels

from taichinav.navigation import scenarios as scen
from taichinav.navigation.field import to_device
from taichinav.wake import wall
from taichinav.wake.file import Wake
from taichinav.wake.schema import WakeFormatError

from .test_scenarios import default_box


def _still(w: Wake, solid, wall_distance=None) -> Wake:
    return Wake(x=w.x, y=w.y, t=np.array([0.0, 1.0]),
                velocity=np.zeros((2, len(w.x), len(w.y), 2), np.float32), solid=solid,
                wall_distance=wall_distance)


def test_the_plant_the_host_and_the_front_share_the_cylinder_below_the_grid_step():
    """On the default 2D wake's grid (0.05 D) the swimmers' body is the cylinder itself, not
    its nodes' staircase: at points strewn within a grid step of r = 0.5 the plant's wall
    distance is r - 0.5 to within 1e-3 D (a fiftieth of a step; the staircase is off by up to
    half a step), and the plant, the host's check and the front at offset 0 all call a point
    inside exactly where it lies inside the circle, outside a 1e-3 D band."""
    box = default_box(2)
    w = _still(box, box.solid)
    assert wall.wall_source(w).startswith("the cylinder")
    field = to_device(w, "float32")
    rng = np.random.default_rng(0)
    r = 0.5 + rng.uniform(-0.05, 0.05, 4000)
    a = rng.uniform(0.0, 2 * np.pi, 4000)
    pts = np.c_[r * np.cos(a), r * np.sin(a)].astype(np.float32)
    d = np.zeros(len(pts), np.float32)
    field.probe_wall(pts, d)
    assert np.abs(d - (r - 0.5)).max() < 1e-3
    clear = np.abs(r - 0.5) > 1e-3
    inside = r < 0.5
    host = scen.in_body(pts, w)
    kern = FrontKernels(field)  # only its wall test compiles
    front = np.zeros(len(pts), np.int32)
    kern.in_body_at(pts, front, len(pts))
    np.testing.assert_array_equal(host[clear], inside[clear])
    np.testing.assert_array_equal(front[clear].astype(bool), inside[clear])
    np.testing.assert_array_equal(host, (d < 0.0))  # the host interpolates as the plant does
    # the staircase of the same nodes puts the wall up to half a step off the circle
    stair = wall.staircase_distance(box.solid, box.spacing)
    off = np.abs(wall.interpolate(stair, box.axes, pts) - (r - 0.5))
    assert off.max() > 0.01


def test_a_body_known_only_by_its_nodes_has_its_wall_halfway_between_them():
    """A square of solid nodes (no cylinder, no wall_distance in the file): the wall lies
    halfway between its solid and fluid nodes, the distance grows as the Euclidean distance
    away from it, and the wake's own wall_distance, where given, is read instead."""
    h = 0.1
    ax = np.round(np.arange(-1.0, 1.0 + h / 2, h), 12)
    X, Y = np.meshgrid(ax, ax, indexing="ij")
    solid = ((np.abs(X) < 0.25) & (np.abs(Y) < 0.25)).astype(np.uint8)  # nodes |x| <= 0.2
    w = _still(Wake(x=ax, y=ax, t=np.zeros(1), velocity=np.zeros((1, 1, 1, 2))), solid)
    assert wall.wall_source(w).startswith("the solid mask")
    d = wall.wall_distance(w)
    i0 = int(np.argmin(np.abs(ax)))
    # along y = 0: the wall at x = 0.25, halfway between the nodes at 0.2 and 0.3
    along = wall.interpolate(d, w.axes, np.c_[np.linspace(0.0, 0.6, 61), np.zeros(61)])
    np.testing.assert_allclose(along[25:], np.linspace(0.0, 0.6, 61)[25:] - 0.25, atol=1e-6)
    assert d[i0, i0] < 0 and d[i0 + 5, i0] > 0
    custom = np.full(solid.shape, 7.0, np.float32)
    custom[solid != 0] = -1.0
    assert wall.wall_distance(_still(w, solid, custom)) is not None
    assert wall.wall_distance(_still(w, solid, custom))[0, 0] == 7.0


def test_a_wall_distance_in_a_file_is_kept_and_checked(tmp_path, capsys):
    """A wake's wall_distance is written and read back; one of the wrong shape, or without
    a solid mask, is refused in one sentence naming the dataset."""
    box = default_box(2)
    w = _still(box, box.solid, wall.cylinder_distance(box.axes) + 0.01)
    path = w.save(tmp_path / "w.h5")
    back = Wake.open(path)
    np.testing.assert_array_equal(back.wall_distance, w.wall_distance)
    assert wall.wall_source(back) == "the file's wall_distance"
    from taichinav.cli.main import main

    assert main(["wake", "info", str(path)]) == 0
    assert "body's wall: the file's wall_distance" in capsys.readouterr().out
    with pytest.raises(WakeFormatError, match="dataset 'wall_distance' has shape"):
        _still(box, box.solid, np.zeros((3, 3), np.float32)).validate()
    with pytest.raises(WakeFormatError, match="dataset 'wall_distance' needs"):
        _still(box, None, np.zeros(box.solid.shape, np.float32)).validate()


def test_a_wall_distance_comes_in_with_a_users_flow(tmp_path):
    """A user's DNS brings its wall below the grid step: from xarray or NetCDF by name (in
    the data's length unit, scaled to D like the axes), from bare arrays in their own axis
    order, and back from a taichinav wake's own Dataset without naming it."""
    import xarray as xr

    from taichinav.wake.dns_import import ImportMapping, import_wake

    box = default_box(2)
    ax_x, ax_y = box.x[:41], box.y[:21]  # 0.05 D steps
    wall_d = np.add.outer(ax_x, ax_y).astype(np.float32)  # any smooth field will do
    solid = (wall_d < -5.5).astype(np.uint8)
    vel = np.ones((2, len(ax_x), len(ax_y), 2), np.float32)
    ds = xr.Dataset({"u": (("t", "x", "y"), vel[..., 0]), "v": (("t", "x", "y"), vel[..., 1]),
                     "body": (("x", "y"), solid), "sdf": (("y", "x"), wall_d.T / 2.0)},
                    coords={"t": [0.0, 1.0], "x": ax_x / 2.0, "y": ax_y / 2.0})
    w = Wake.from_xarray(ds, solid="body", wall_distance="sdf", length_scale=2.0)
    np.testing.assert_allclose(w.wall_distance, wall_d, atol=1e-6)
    back = Wake.from_xarray(w.to_xarray())
    np.testing.assert_array_equal(back.wall_distance, w.wall_distance)
    np.testing.assert_array_equal(back.solid, w.solid)
    src = tmp_path / "dns.npz"
    np.savez(src, x=ax_x, y=ax_y, t=np.array([0.0, 1.0]), u=vel[..., 0].transpose(0, 2, 1),
             v=vel[..., 1].transpose(0, 2, 1), mask=solid.T, dist=wall_d.T)  # (t, y, x)
    m = ImportMapping(solid="mask", wall_distance="dist", layout="tyx")
    np.testing.assert_allclose(Wake.open(import_wake(src, tmp_path / "w.h5", m, 300.0))
                               .wall_distance, wall_d, atol=1e-6)


def _shear_layer(omega: float = 10.0) -> tuple[Wake, float]:
    """u = omega (r - 1/2) e_theta round the cylinder on the default 2D grid, 0 at the solid
    nodes (as a wake stores them), two snapshots."""
    box = default_box(2)
    X, Y = np.meshgrid(box.x, box.y, indexing="ij")
    r = np.hypot(X, Y)
    speed = np.where(r >= 0.5, omega * (r - 0.5), 0.0)
    u = np.stack([-speed * Y / np.maximum(r, 1e-9), speed * X / np.maximum(r, 1e-9)], -1)
    v = np.repeat(u[None].astype(np.float32), 2, 0)
    return Wake(x=box.x, y=box.y, t=np.array([0.0, 1.0]), velocity=v, solid=box.solid), omega


def test_no_slip_ghosts_make_the_field_vanish_on_the_wall_and_leave_the_fluid_alone():
    """A wake stores 0 at its solid nodes, so on the wall the interpolated velocity is a share
    of the nearest fluid nodes' and slips. A shear layer round the cylinder on the default
    grid, u = omega (r - 1/2) e_theta in the fluid, 0 at the solid nodes: the stored field
    slips on r = 1/2 by a sizeable share of omega h; with no_slip_ghosts the wall's largest
    speed falls tenfold, half a step out the speed is the profile's (to 5%), and every
    fluid node and the field beyond a cell of the wall are untouched."""
    w, omega = _shear_layer()
    box, v, h = default_box(2), w.velocity, float(w.spacing[0])
    r = np.hypot(*np.meshgrid(w.x, w.y, indexing="ij"))
    g = wall.no_slip_ghosts(w)
    a = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)

    def speed_at(wake, radius):
        pts = np.c_[radius * np.cos(a), radius * np.sin(a)]
        comp = [wall.interpolate(np.asarray(wake.velocity[0][..., c]), wake.axes, pts)
                for c in range(2)]
        return np.hypot(*comp)

    slip = speed_at(w, 0.5).max()
    assert slip > 0.1 * omega * h
    assert speed_at(g, 0.5).max() < 0.1 * slip
    half = speed_at(g, 0.5 + h / 2)
    assert np.abs(half - omega * h / 2).max() < 0.05 * omega * h / 2  # stored: 11% off
    fluid = r >= 0.5
    np.testing.assert_array_equal(g.velocity[:, fluid], w.velocity[:, fluid])
    far = 0.5 + np.sqrt(2) * h + 1e-6
    np.testing.assert_allclose(speed_at(g, far), speed_at(w, far), atol=1e-5)
    np.testing.assert_array_equal(w.no_slip().velocity, g.velocity)  # the method's the same
    nobody = Wake(x=box.x, y=box.y, t=w.t, velocity=v)
    assert wall.no_slip_ghosts(nobody) is nobody and nobody.no_slip() is nobody


def test_a_config_asks_for_the_no_slip_wall_and_its_runs_and_limits_get_it(tmp_path):
    """`[wake] no_slip` (a bool, nothing else; true by default): the run's wake is the file's
    with its ghosts (cached apart, the file's sha256), a stored limit of the stored field is
    not reused for it, and a front on it has no wall check (the field vanishes on the wall)
    while one on the stored field has."""
    from taichinav.config import ConfigError, ExperimentConfig, loads
    from taichinav.limit.settings import LimitSettings
    from taichinav.limit.solve_rows import identity
    from taichinav.navigation.run_loop import wake_of

    path = _shear_layer()[0].save(tmp_path / "shear.h5")
    cfg = loads('[wake]\nsource = "file"\npath = "x.h5"\nno_slip = true\n')
    assert cfg.wake.no_slip is True
    with pytest.raises(ConfigError):
        loads("[wake]\nno_slip = 1\n")
    _, stored, sha = wake_of(path)
    _, ghosts, sha_ghosts = wake_of(path, no_slip=True)
    assert sha_ghosts == sha and wake_of(path, no_slip=True)[1] is ghosts  # cached
    np.testing.assert_array_equal(ghosts.velocity, stored.no_slip().velocity)
    assert not np.array_equal(ghosts.velocity, stored.velocity)
    plain = cfg.replace(wake={"no_slip": False})
    assert identity(cfg, sha, LimitSettings()) != identity(plain, sha, LimitSettings())
    assert ExperimentConfig().wake.no_slip is True
    limit = ExperimentConfig().limit
    assert limit.settings(2, no_slip=False).wall_check is True
    assert limit.settings(2, no_slip=True).wall_check is False


def test_solve_limit_flies_the_field_with_its_ghosts_unless_asked_not_to():
    """tn.solve_limit solves on the field `run` flies its swimmers in: the wake with its
    no-slip ghosts, whose speed on the wall is a small share of the stored field's."""
    from taichinav import api

    w, omega = _shear_layer()
    h = float(w.spacing[0])
    on_wall = 0.5 * np.c_[np.cos(np.linspace(0, 2 * np.pi, 90)),
                          np.sin(np.linspace(0, 2 * np.pi, 90))]
    speeds = {}
    for no_slip in (True, False):
        api.solve_limit(w, start=(1.0, 0.0), bounds=(0.9, 0.2), max_time=0.2,
                        no_slip=no_slip)
        field = api._FIELDS[(id(w), "auto", no_slip)][1]
        vel = np.zeros((len(on_wall), 2), np.float32)
        field.probe(on_wall.astype(np.float32), np.zeros(len(on_wall), np.float32), vel,
                    np.zeros(len(on_wall), np.int32))
        speeds[no_slip] = np.hypot(*vel.T).max()
    assert speeds[False] > 0.15 * omega * h  # stored: it slips
    assert speeds[True] < 0.1 * speeds[False]


def test_the_speed_along_a_wall_is_the_boxs_extent_less_the_stream_against_it():
    """speed_along_wall, the crawl's linear programme: on still water a swimmer holding a wall
    whose tangent is t makes the box's extent along t where the box's far corner points off
    the wall (0.2 / cos 45deg = 0.283 U on the cylinder's upstream face, not the corner's
    0.78); a stream against it along the wall takes its speed off one for one; a stream off
    the wall faster than the box can answer leaves no control (-inf); a stream onto the wall
    never slows it."""
    from taichinav.analysis.wall_crawl import speed_along_wall

    psi = np.radians([20.0, 45.0, 60.0])
    t = np.c_[-np.sin(psi), np.cos(psi)]  # towards the upstream stagnation point
    n = np.c_[-np.cos(psi), -np.sin(psi)]  # out of the body, its lower half
    extent = np.minimum(0.9 / np.sin(psi), 0.2 / np.cos(psi))
    still = speed_along_wall(np.zeros((3, 2)), t, n)
    np.testing.assert_allclose(still, extent, rtol=1e-9)
    assert still[1] < 0.5 * (0.9 + 0.2) * np.sqrt(0.5)  # not the corner's projection
    np.testing.assert_allclose(speed_along_wall(-0.1 * t, t, n), extent - 0.1, rtol=1e-9)
    assert np.all(np.isneginf(speed_along_wall(2.0 * n, t, n)))
    assert np.all(speed_along_wall(-0.3 * n, t, n) >= still - 1e-12)
