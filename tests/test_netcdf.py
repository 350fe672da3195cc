"""Files that xarray opens with named dimensions, wakes from xarray and NetCDF (CF axes), and
what cannot be a wake refused in one sentence."""

import h5py
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from taichinav.cli.main import main
from taichinav.limit.tstar import LimitResult, add_classes, write_limit
from taichinav.navigation.results import Results, read_results, to_xarray, write_results
from taichinav.wake import analytic
from taichinav.wake.file import Wake, WakeFormatError, WakeWriter, read_wake, write_wake


def opened(path, **kw):
    ds = xr.open_dataset(path, engine="h5netcdf", **kw)
    assert not any(str(d).startswith("phony_dim") for d in ds.dims), ds.dims
    return ds


def small_results(n=5, dim=2, ns=4):
    rng = np.random.default_rng(0)
    res = Results(start=rng.normal(size=(n, dim)).astype(np.float32),
                  target=rng.normal(size=(n, dim)).astype(np.float32),
                  release_time=np.arange(n, dtype=float), group=np.zeros(n, np.int32),
                  pair=np.arange(n, dtype=np.int32), time=np.arange(ns) * 0.5,
                  attrs={"config": "name = 'x'\n", "seed": 0})
    res.status[:] = [1, 2, 1, 3, 1]
    res.nav_time[res.status == 1] = 2.5
    res.t_star = np.full(n, 2.0)
    return res


def test_a_results_file_opens_in_xarray_with_named_dimensions(tmp_path):
    res = small_results()
    p = write_results(tmp_path / "r.h5", res)
    with opened(p) as ds:
        assert ds.trajectory.dims == ("swimmer", "time", "axis")
        assert ds.start.dims == ("swimmer", "axis") and ds.status.dims == ("swimmer",)
        assert list(ds.axis.values) == ["x", "y"] and ds.sizes["swimmer"] == 5
        np.testing.assert_array_equal(ds.time.values, res.time)
        np.testing.assert_array_equal(ds.nav_time.values, res.nav_time)
        assert ds.attrs["format"] == "taichinav.results" and ds.attrs["seed"] == 0
        mem = to_xarray(read_results(p))
        for name in ("start", "status", "nav_time", "trajectory", "t_star"):
            assert mem[name].dims == ds[name].dims
            np.testing.assert_array_equal(mem[name].values, ds[name].values)


def test_a_wake_file_opens_in_xarray_and_its_data_is_written_once(tmp_path):
    wake = analytic.karman(extent=((-1, 3), (-1, 1)), spacing=0.25, dt_snap=0.5)
    wake.solid = np.zeros(wake.velocity.shape[1:-1], np.uint8)
    wake.diagnostics = {"time": np.arange(4.0), "cd": np.ones(4), "spectrum": np.ones(7)}
    p = write_wake(tmp_path / "w.h5", wake)
    with h5py.File(p, "r") as f:
        assert f["velocity"].chunks == (1, *wake.velocity.shape[1:])  # one per snapshot
    with opened(p) as ds:
        assert ds.velocity.dims == ("t", "x", "y", "axis") and ds.solid.dims == ("x", "y")
        np.testing.assert_array_equal(ds.velocity.values, wake.velocity)
        np.testing.assert_array_equal(ds.x.values, wake.x)
        assert bool(ds.attrs["time_periodic"]) and ds.attrs["format"] == "taichinav.wake"
    with opened(p, group="diagnostics") as dg:
        assert dg.cd.dims == ("time",) and dg.spectrum.dims == ("spectrum_index",)
    assert read_wake(p).velocity.shape == wake.velocity.shape


def test_a_streamed_3d_wake_file_opens_in_xarray(tmp_path):
    head = analytic.uniform((1.0, 0.0, 0.0), extent=((0, 2), (0, 1)), spacing=0.5,
                            z_extent=(0, 1.0))
    shape = head.velocity.shape[1:]
    head.t = np.arange(3) * 0.1
    with WakeWriter(tmp_path / "w3.h5", head, 3, dtype=np.float16) as w:
        for _ in range(3):
            w.append(np.ones(shape, np.float32))
    with opened(tmp_path / "w3.h5") as ds:
        assert ds.velocity.dims == ("t", "x", "y", "z", "axis")
        assert list(ds.axis.values) == ["x", "y", "z"] and ds.velocity.dtype == np.float16


def test_a_limit_file_opens_in_xarray(tmp_path):
    lim = LimitResult(t_star=np.array([1.0, np.inf, 3.0]), group=np.zeros(3, np.int32),
                      mode="to_target", anchor=np.zeros(2), max_time=5.0, margin=0.5,
                      solve_horizon=5.5, identity="{}", attrs={"bounds": [0.9, 0.2]})
    p = write_limit(tmp_path / "limit_2d.h5", lim)
    add_classes(p, np.array([1, 2, 0], np.uint8))
    with opened(p) as ds:
        assert ds.t_star.dims == ds["class"].dims == ("swimmer",)


def test_files_without_dimension_scales_still_read(tmp_path):
    """Files written before the dimension scales: the same datasets, nothing attached."""
    new_w = write_wake(tmp_path / "new.h5", analytic.rotation(spacing=0.25))
    new_r = write_results(tmp_path / "newr.h5", small_results())
    for new, old in ((new_w, tmp_path / "old.h5"), (new_r, tmp_path / "oldr.h5")):
        with h5py.File(new, "r") as f, h5py.File(old, "w") as g:
            for k, v in f.attrs.items():
                g.attrs[k] = v
            for name, ds in f.items():
                if name not in ("axis", "swimmer"):
                    g.create_dataset(name, data=ds[()])
    np.testing.assert_array_equal(read_wake(tmp_path / "old.h5").velocity,
                                  read_wake(new_w).velocity)
    np.testing.assert_array_equal(read_results(tmp_path / "oldr.h5").trajectory,
                                  read_results(new_r).trajectory)
    assert Wake.open(tmp_path / "old.h5").to_xarray().velocity.dims == ("t", "x", "y", "axis")


def test_a_wake_round_trips_through_xarray():
    wake = analytic.double_gyre(spacing=0.1, snapshots=10)
    back = Wake.from_xarray(wake.to_xarray())
    np.testing.assert_array_equal(back.velocity, wake.velocity)
    np.testing.assert_array_equal(back.t, wake.t)
    assert back.time_periodic and back.period == wake.period and back.source == wake.source


def ocean(nan=False, w=False):
    """A CF-style ocean-model slice: (time, depth, lat, lon), latitude decreasing, velocity
    components by standard name, a datetime time axis."""
    lon = np.linspace(0.0, 4.0, 9)
    lat = np.linspace(2.0, -2.0, 5)
    time = pd.date_range("2020-01-01", periods=3, freq="10s")
    shape = (3, 1, 5, 9)
    LON = np.broadcast_to(lon, shape)
    LAT = np.broadcast_to(lat[:, None], shape)
    u = (1.0 + 0.1 * LAT).copy()
    v = (0.05 * LON).copy()
    if nan:
        u[1, 0, 2, 3] = np.nan
    data = {"uo": (("time", "depth", "lat", "lon"), u,
                   {"standard_name": "eastward_sea_water_velocity", "units": "m s-1"}),
            "vo": (("time", "depth", "lat", "lon"), v,
                   {"standard_name": "northward_sea_water_velocity", "units": "m s-1"})}
    if w:
        data["wo"] = (("time", "depth", "lat", "lon"), 0 * u,
                      {"standard_name": "upward_sea_water_velocity"})
    return xr.Dataset(data, coords={
        "time": ("time", time, {"axis": "T"}), "depth": ("depth", [5.0], {"axis": "Z"}),
        "lat": ("lat", lat, {"axis": "Y", "units": "m"}),
        "lon": ("lon", lon, {"axis": "X", "units": "m"})})


@pytest.mark.parametrize("engine", ["h5netcdf", "scipy"])  # NetCDF-4 and NetCDF-3
def test_cli_imports_netcdf_with_cf_axes(tmp_path, engine, capsys):
    src = tmp_path / "ocean.nc"
    ocean().to_netcdf(src, engine=engine)
    out = tmp_path / "w.h5"
    assert main(["wake", "import", str(src), "--out", str(out), "--re", "1000"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    wk = read_wake(out)
    assert wk.dim == 2 and wk.velocity.shape == (3, 9, 5, 2)
    np.testing.assert_allclose(wk.y, np.linspace(-2, 2, 5))  # flipped to increasing
    np.testing.assert_allclose(wk.t, [0, 10, 20])  # seconds since the first snapshot
    np.testing.assert_allclose(wk.velocity[0, :, :, 0], np.broadcast_to(1.0 + 0.1 * wk.y, (9, 5)),
                               atol=1e-6)
    np.testing.assert_allclose(wk.velocity[0, :, :, 1],
                               np.broadcast_to(0.05 * wk.x[:, None], (9, 5)), atol=1e-6)
    assert wk.reynolds == 1000


def test_a_non_uniform_axis_is_resampled_and_the_flow_kept():
    x = np.array([0.0, 0.1, 0.2, 0.35, 0.5, 0.6, 0.8, 1.0])
    y = np.linspace(0, 1, 3)
    X, Y = np.meshgrid(x, y, indexing="ij")
    ds = xr.Dataset({"u": (("x", "y"), 2 * X), "v": (("x", "y"), 0 * X + Y)},
                    coords={"x": x, "y": y})
    wk = Wake.from_xarray(ds)
    np.testing.assert_allclose(np.diff(wk.x), 0.1 * np.ones(10), rtol=1e-9)  # finest step
    np.testing.assert_allclose(wk.velocity[0, :, 1, 0], 2 * wk.x, atol=1e-6)  # linear: exact
    assert wk.t.tolist() == [0.0] and "resampled x" in wk.source


@pytest.mark.parametrize("case, words", [
    ("log_axis", "is not uniform"),
    ("no_v", "no v velocity component"),
    ("nan", "contains NaN or Inf at 1 values"),
    ("levels_no_w", "no w velocity component"),
    ("extra_dim", "that is not an axis"),
    ("repeated", "not strictly monotonic"),
])
def test_what_cannot_be_a_wake_is_refused_in_one_sentence(tmp_path, case, words, capsys):
    ds = ocean(nan=case == "nan")
    if case == "log_axis":
        ds = ds.assign_coords(lon=("lon", np.logspace(0, 3, 9), {"axis": "X"}))
    elif case == "no_v":
        ds = ds.drop_vars("vo")
    elif case == "levels_no_w":
        ds = xr.concat([ds, ds.assign_coords(depth=[10.0])], "depth")
    elif case == "extra_dim":
        ds = xr.concat([ds, ds], "member")
    elif case == "repeated":
        ds = ds.assign_coords(lon=("lon", np.r_[0.0, 0.0, np.arange(1.0, 8.0)], {"axis": "X"}))
    with pytest.raises(WakeFormatError, match=words):
        Wake.from_xarray(ds)
    src = tmp_path / "bad.nc"
    ds.to_netcdf(src, engine="h5netcdf")
    assert main(["wake", "import", str(src), "--out", str(tmp_path / "w.h5"), "--re", "1"]) == 2
    err = capsys.readouterr().err
    assert words in err and err.strip().count("\n") == 0 and "Traceback" not in err
    assert not (tmp_path / "w.h5").exists()
