"""Wakes to and from xarray: a user's NetCDF (CFD or ocean-model output, CF-style axes) or a
flow built in a notebook, and a wake as an xarray.Dataset.

A wake needs velocity components on a grid whose axes are uniform and increasing. Axes are
found by their CF ``axis`` attribute (X, Y, Z, T), their ``standard_name``, or their name;
components by name (u, v, w, ...), ``standard_name`` (sea_water_x_velocity, eastward_wind,
...), or one variable with a component dimension of length dim. A decreasing axis is
flipped; a non-uniform one is resampled linearly onto a uniform axis at its finest spacing
when that stays small; a datetime time axis becomes seconds since its first value. What
cannot be a wake (no such axis or component, a dimension that is no axis, an axis that
cannot be resampled, NaN or Inf) is refused with one sentence (WakeFormatError).

xarray is imported when a function here is called, never with taichinav.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..provenance import code_version
from .file import AXES, FORMAT, VERSION, Wake, WakeFormatError, check_finite

AXIS_NAMES = {
    "x": ("x", "X", "xc", "x_c", "lon", "longitude", "nav_lon"),
    "y": ("y", "Y", "yc", "y_c", "lat", "latitude", "nav_lat"),
    "z": ("z", "Z", "zc", "z_c", "depth", "lev", "level", "height", "altitude"),
    "t": ("t", "time", "T", "times"),
}
AXIS_STANDARD_NAMES = {
    "x": ("projection_x_coordinate", "grid_longitude", "longitude"),
    "y": ("projection_y_coordinate", "grid_latitude", "latitude"),
    "z": ("depth", "height", "altitude", "model_level_number"),
    "t": ("time",),
}
COMPONENT_NAMES = {
    "u": ("u", "U", "ux", "u_x", "uo", "water_u", "vx", "velocity_x"),
    "v": ("v", "V", "uy", "u_y", "vo", "water_v", "vy", "velocity_y"),
    "w": ("w", "W", "uz", "u_z", "wo", "water_w", "vz", "velocity_z"),
}
COMPONENT_STANDARD_NAMES = {
    "u": ("sea_water_x_velocity", "eastward_sea_water_velocity", "x_wind", "eastward_wind",
          "x_velocity"),
    "v": ("sea_water_y_velocity", "northward_sea_water_velocity", "y_wind", "northward_wind",
          "y_velocity"),
    "w": ("upward_sea_water_velocity", "upward_air_velocity", "z_velocity"),
}
COMPONENT_DIMS = ("axis", "component", "components", "comp", "dim", "direction")
# resampling a non-uniform axis at its finest spacing may grow it at most this much
MAX_RESAMPLE_GROWTH = 4.0
NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".cdf")


def is_netcdf(path: str | Path) -> bool:
    """Whether `path` is to be read as NetCDF (by suffix, or NetCDF-3's magic bytes)."""
    path = Path(path)
    if path.suffix.lower() in NETCDF_SUFFIXES:
        return True
    try:
        with open(path, "rb") as f:
            return f.read(3) == b"CDF"
    except OSError:
        return False


def open_netcdf(path: str | Path):
    """An xarray.Dataset of a NetCDF file: NetCDF-4/HDF5 through h5netcdf, NetCDF-3 through
    scipy (no netCDF C library needed)."""
    import xarray as xr

    path = Path(path)
    if not path.exists():
        raise WakeFormatError(f"{path}: no such file")
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic[:3] == b"CDF":
        engine = "scipy"
    elif magic[:8] == b"\x89HDF\r\n\x1a\n":
        engine = "h5netcdf"
    else:
        raise WakeFormatError(f"{path}: not a NetCDF file (neither NetCDF-3 nor NetCDF-4/HDF5)")
    try:
        return xr.open_dataset(path, engine=engine, phony_dims="sort") if engine == "h5netcdf" \
            else xr.open_dataset(path, engine=engine)
    except (OSError, ValueError, TypeError) as e:
        raise WakeFormatError(f"{path}: xarray cannot open it as NetCDF ({e})") from None


def wake_to_dataset(wake: Wake):
    """The xarray.Dataset of a wake (see Wake.to_xarray)."""
    import xarray as xr

    grid = AXES[:wake.dim]
    coords = {"t": ("t", np.asarray(wake.t, np.float64), {"units": "D/U"})}
    for label, a in zip(grid, wake.axes):
        coords[label] = (label, np.asarray(a, np.float64), {"units": "D"})
    coords["axis"] = ("axis", list(grid))
    data = {"velocity": (("t", *grid, "axis"), np.asarray(wake.velocity), {"units": "U"})}
    if wake.solid is not None:
        data["solid"] = (grid, np.asarray(wake.solid, np.uint8))
    if wake.wall_distance is not None:
        data["wall_distance"] = (grid, np.asarray(wake.wall_distance, np.float32),
                                 {"units": "D"})
    attrs = {"format": FORMAT, "version": VERSION, "dim": wake.dim,
             "reynolds": float(wake.reynolds), "time_periodic": bool(wake.time_periodic),
             "span_periodic": bool(wake.span_periodic), "source": str(wake.source)}
    if wake.time_periodic:
        attrs["period"] = float(wake.period)
    attrs.update(wake.attrs)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _find_axis(ds, label: str, given: str | None, where: str) -> str | None:
    """The name of the dimension that is axis `label` (x, y, z, t), or None."""
    if given:
        if given not in ds.dims:
            raise WakeFormatError(f"{where}: no dimension '{given}' for the {label} axis (its "
                                  f"dimensions: {', '.join(map(str, ds.dims))})")
        return given
    for name in ds.dims:  # the CF axis attribute, then the standard name, then the name
        if name in ds.coords and str(ds[name].attrs.get("axis", "")).lower() == label:
            return name
    for name in ds.dims:
        if name in ds.coords and ds[name].attrs.get("standard_name") in \
                AXIS_STANDARD_NAMES[label]:
            return name
    for cand in AXIS_NAMES[label]:
        if cand in ds.dims:
            return cand
    return None


def _find_component(ds, comp: str, given: str | None, where: str):
    if given:
        if given not in ds.data_vars:
            raise WakeFormatError(f"{where}: no variable '{given}' for the {comp} component "
                                  f"(its variables: {', '.join(map(str, ds.data_vars))})")
        return ds[given]
    for var in ds.data_vars.values():
        if var.attrs.get("standard_name") in COMPONENT_STANDARD_NAMES[comp]:
            return var
    for cand in COMPONENT_NAMES[comp]:
        if cand in ds.data_vars:
            return ds[cand]
    return None


def _uniform_axis(values: np.ndarray, label: str, where: str) -> np.ndarray | None:
    """None if `values` is uniform and increasing already, else the uniform axis to
    resample onto (or a refusal)."""
    d = np.diff(values)
    if d.size == 0:
        return None
    if np.any(d <= 0):
        raise WakeFormatError(f"{where}: axis '{label}' is not strictly monotonic (repeated "
                              "or unordered values): it cannot be resampled onto a uniform "
                              "axis")
    if np.max(np.abs(d - d.mean())) <= 1e-6 * abs(d.mean()) + 1e-9:
        return None
    step = float(d.min())
    n = int(np.ceil((values[-1] - values[0]) / step - 1e-9)) + 1
    if n > MAX_RESAMPLE_GROWTH * len(values):
        raise WakeFormatError(f"{where}: axis '{label}' is not uniform (spacing from "
                              f"{d.min():.4g} to {d.max():.4g}); at its finest spacing it "
                              f"would need {n} nodes instead of {len(values)}: resample it "
                              "onto a uniform axis first")
    return values[0] + (values[-1] - values[0]) * np.arange(n) / (n - 1)


def wake_from_dataset(ds, reynolds: float = float("nan"), *, x: str | None = None,
                      y: str | None = None, z: str | None = None, t: str | None = None,
                      u: str | None = None, v: str | None = None, w: str | None = None,
                      velocity: str | None = None, solid: str | None = None,
                      wall_distance: str | None = None, length_scale: float = 1.0,
                      velocity_scale: float = 1.0,
                      time_periodic: bool | None = None, period: float | None = None,
                      span_periodic: bool | None = None, dtype: str = "float32",
                      source: str | None = None, name: str = "<dataset>") -> Wake:
    """A Wake from an xarray.Dataset (see the module docstring for what is found how).

    Parameters
    ----------
    ds : xarray.Dataset
    reynolds : Reynolds number U D / nu of the flow (NaN: unknown; a taichinav wake's own
        attribute when ds is one)
    x, y, z, t : names of the dimensions that are the axes (default: found)
    u, v, w, velocity : names of the component variables, or of one variable with a
        component dimension (default: found)
    solid : name of a variable (x, y[, z]) that is nonzero inside the body
    wall_distance : name of a variable (x, y[, z]): the signed distance to the body's surface,
        positive in the fluid, in the data's length unit (the wall below the grid step;
        taichinav.wake.wall). A taichinav wake's own `solid` and `wall_distance` are read
        without naming them
    length_scale, velocity_scale : the data's length unit in D and speed unit in U; times
        scale by length_scale / velocity_scale (a datetime axis counts seconds)
    time_periodic, period : the flow repeats with `period` (in the data's time unit)
    span_periodic : 3D, z wraps
    dtype : "float32" or "float16", the stored velocity
    name : how refusals name the data (a file's path)
    """
    where = name
    own = ds.attrs.get("format") == FORMAT  # a taichinav wake written to NetCDF
    names = {lab: _find_axis(ds, lab, given, where)
             for lab, given in (("x", x), ("y", y), ("z", z), ("t", t))}
    for lab in ("x", "y"):
        if names[lab] is None:
            raise WakeFormatError(f"{where}: no {lab} axis found (a dimension named "
                                  f"{'/'.join(AXIS_NAMES[lab][:4])}..., or a coordinate with "
                                  f"axis = '{lab.upper()}'); name it with {lab}=")
    if velocity is None and u is None and "velocity" in ds.data_vars:
        velocity = "velocity"
    if velocity is not None:
        if velocity not in ds.data_vars:
            raise WakeFormatError(f"{where}: no variable '{velocity}'")
        var = ds[velocity]
        cdim = next((d for d in var.dims if d in COMPONENT_DIMS), None)
        if cdim is None:
            raise WakeFormatError(f"{where}: variable '{velocity}' has no component "
                                  f"dimension (one of {', '.join(COMPONENT_DIMS)})")
        comps = [var.isel({cdim: k}, drop=True) for k in range(var.sizes[cdim])]
    else:
        comps = [_find_component(ds, c, g, where) for c, g in (("u", u), ("v", v))]
        for c, var in zip("uv", comps):
            if var is None:
                raise WakeFormatError(f"{where}: no {c} velocity component found (a variable "
                                      f"named {'/'.join(COMPONENT_NAMES[c][:5])}... or with "
                                      f"a CF standard_name such as "
                                      f"{COMPONENT_STANDARD_NAMES[c][0]}); name it with {c}=")
        wv = _find_component(ds, "w", w, where)
        if wv is not None:
            comps.append(wv)
    zdim = names["z"]
    # a single z level with two components is a 2D flow (a 2D slice of an ocean model)
    three = zdim is not None and (ds.sizes[zdim] > 1 or len(comps) == 3)
    if three and len(comps) != 3:
        raise WakeFormatError(f"{where}: the flow has a z axis ('{zdim}', {ds.sizes[zdim]} "
                              "levels) but no w velocity component; name it with w=, or "
                              "select one level")
    if not three and len(comps) == 3 and zdim is None:
        raise WakeFormatError(f"{where}: a w component but no z axis; name it with z=")
    if not three:
        comps = comps[:2]
    dim = 3 if three else 2
    grid = [names[lab] for lab in AXES[:dim]]
    tdim = names["t"]
    order = ([tdim] if tdim else []) + grid
    arrays = []
    for k, var in enumerate(comps):
        extra = [d for d in var.dims if d not in order]
        for d in extra:
            if var.sizes[d] != 1:
                raise WakeFormatError(f"{where}: variable '{var.name or 'velocity'}' has a "
                                      f"dimension '{d}' ({var.sizes[d]} values) that is not "
                                      "an axis of the wake: select one value of it")
        var = var.squeeze(extra, drop=True) if extra else var
        missing = [d for d in grid if d not in var.dims]
        if missing:
            raise WakeFormatError(f"{where}: component {'uvw'[k]} "
                                  f"('{var.name}') does not vary along {', '.join(missing)}")
        arrays.append(var.transpose(*[d for d in order if d in var.dims]))
    # coordinate values: flip decreasing axes, resample non-uniform ones
    coords = {}
    for d in order:
        if d not in ds.coords:
            raise WakeFormatError(f"{where}: dimension '{d}' has no coordinate values")
        vals = np.asarray(ds[d].values)
        if np.issubdtype(vals.dtype, np.datetime64):
            vals = (vals - vals[0]) / np.timedelta64(1, "s")
        vals = vals.astype(np.float64)
        if not np.all(np.isfinite(vals)):
            raise WakeFormatError(f"{where}: axis '{d}' contains NaN or Inf")
        coords[d] = vals
    flip = [d for d in order if len(coords[d]) > 1 and coords[d][-1] < coords[d][0]]
    arrays = [a.assign_coords({d: coords[d] for d in order if d in a.dims}) for a in arrays]
    if flip:
        arrays = [a.isel({d: slice(None, None, -1) for d in flip if d in a.dims})
                  for a in arrays]
        coords.update({d: coords[d][::-1] for d in flip})
    targets = {d: _uniform_axis(coords[d], d, where) for d in order}
    targets = {d: a for d, a in targets.items() if a is not None}
    if targets:
        arrays = [a.interp({d: targets[d] for d in targets if d in a.dims}) for a in arrays]
        coords.update(targets)
    vel = np.stack([np.asarray(a.values, np.float64) for a in arrays], -1)
    if tdim is None:
        vel = vel[None]
    scale_t = length_scale / velocity_scale
    tt = coords[tdim] * scale_t if tdim else np.zeros(1)
    bad = ~np.isfinite(vel)
    if bad.any():
        first = np.unravel_index(int(np.argmax(bad)), bad.shape)
        at = ", ".join(f"{lab} = {coords[d][i] * (scale_t if lab == 't' else length_scale):.4g}"
                       for lab, d, i in zip(["t"] + list(AXES[:dim]), [tdim] + grid, first)
                       if d is not None)
        raise WakeFormatError(f"{where}: the velocity contains NaN or Inf at {int(bad.sum())} "
                              f"values (the first at {at}): a wake needs a finite velocity "
                              "everywhere (fill land or the body, and mark it with solid=)")
    vel = (vel * velocity_scale).astype(np.float16 if dtype == "float16" else np.float32)
    if own:  # a taichinav wake's body comes back without being named
        solid = solid or ("solid" if "solid" in ds.data_vars else None)
        wall_distance = wall_distance or ("wall_distance" if "wall_distance" in ds.data_vars
                                          else None)

    def on_grid(var, what, method):
        """A variable on the wake's grid (x, y[, z]): flipped and resampled as the axes."""
        if var not in ds.data_vars:
            raise WakeFormatError(f"{where}: no variable '{var}' for the {what}")
        sv = ds[var]
        sv = sv.squeeze([d for d in sv.dims if d not in grid], drop=True).transpose(*grid)
        if flip:
            sv = sv.isel({d: slice(None, None, -1) for d in flip if d in sv.dims})
        if targets:
            sv = sv.assign_coords({d: coords[d] for d in grid if d not in targets}).interp(
                {d: targets[d] for d in grid if d in targets}, method=method)
        return np.asarray(sv.values, np.float64)

    mask = None
    if solid is not None:
        mask = (np.nan_to_num(on_grid(solid, "solid mask", "nearest")) != 0).astype(np.uint8)
    wall = None
    if wall_distance is not None:
        wall = (on_grid(wall_distance, "wall distance", "linear")
                * length_scale).astype(np.float32)
    attrs = dict(ds.attrs) if own else {}
    if time_periodic is None:
        time_periodic = bool(attrs.get("time_periodic", False))
        if period is None and time_periodic:
            period = float(attrs["period"]) / scale_t
    if span_periodic is None:
        span_periodic = bool(attrs.get("span_periodic", False))
    if not np.isfinite(reynolds) and "reynolds" in attrs:
        reynolds = float(attrs["reynolds"])
    if source is None:
        source = (str(attrs["source"]) if own else
                  f"from xarray ({name}) by taichinav {code_version()} (length scale "
                  f"{length_scale}, velocity scale {velocity_scale}"
                  + (", resampled " + ", ".join(targets) if targets else "") + ")")
    extra = {k: val for k, val in attrs.items()
             if k not in ("format", "version", "dim", "reynolds", "time_periodic", "period",
                          "span_periodic", "source")}
    wake = Wake(x=coords[grid[0]] * length_scale, y=coords[grid[1]] * length_scale,
                z=coords[grid[2]] * length_scale if dim == 3 else None, t=tt, velocity=vel,
                reynolds=float(reynolds), time_periodic=bool(time_periodic),
                period=None if not time_periodic or period is None else float(period) * scale_t,
                span_periodic=bool(span_periodic) and dim == 3, source=source, solid=mask,
                wall_distance=wall, attrs=extra)
    wake.validate(where)
    check_finite(where, wake.velocity)  # float16 may overflow
    return wake


def import_netcdf(src: str | Path, out: str | Path, reynolds: float, **options) -> Path:
    """`taichinav wake import` of a NetCDF file: read it with xarray, convert it
    (wake_from_dataset's options) and write the wake file. Returns the path written."""
    src = Path(src)
    with open_netcdf(src) as ds:
        wake = wake_from_dataset(ds, reynolds=reynolds, name=str(src), **options)
    return wake.save(out)
