"""Named dimensions in taichinav's HDF5 files, as netCDF-4 names them (HDF5 dimension scales).

Every file kind (wake, results, limit) keeps its schema and adds dimension scales, so
``xarray.open_dataset(path, engine="h5netcdf")`` opens it with named dimensions and
coordinates (swimmer, time, axis, t, x, y, z) instead of ``phony_dim_0``. A dataset that is
a coordinate (``x``, ``t``, ``time``, and ``axis``: the labels "x", "y"[, "z"] of a vector's
components) becomes its own dimension's scale; a dimension without one (``swimmer``) gets
the netCDF-4 convention's placeholder: a dataset of that name, never written (no storage
allocated), whose ``NAME`` attribute says "This is a netCDF dimension but not a netCDF
variable." Attaching scales writes attributes only: a dataset's data is never rewritten.
"""

from __future__ import annotations

import h5py
import numpy as np

NOT_A_VARIABLE = b"This is a netCDF dimension but not a netCDF variable."


def dimension(group: h5py.Group, name: str, size: int) -> h5py.Dataset:
    """A dimension `name` of `size` without a coordinate variable (netCDF-4's convention)."""
    ds = group.create_dataset(name, shape=(int(size),), dtype=">f4")
    ds.make_scale(NOT_A_VARIABLE + f"{int(size):10}".encode("ascii"))
    return ds


def coordinate(group: h5py.Group, name: str) -> h5py.Dataset:
    """Make the 1-D dataset `name` the scale of the dimension of the same name."""
    ds = group[name]
    if not h5py.h5ds.is_scale(ds.id):
        ds.make_scale(name)
    return ds


def axis_labels(group: h5py.Group, dim: int) -> h5py.Dataset:
    """The coordinate `axis` of a vector's components: "x", "y"[, "z"] (strings)."""
    group.create_dataset("axis", data=np.array(list("xyz"[:dim]), dtype=h5py.string_dtype()))
    return coordinate(group, "axis")


def label(group: h5py.Group, dataset: str, dims: tuple[str, ...]) -> None:
    """Attach the scales `dims` (one per axis, in order) to `dataset`."""
    ds = group[dataset]
    if len(dims) != ds.ndim:
        raise ValueError(f"dataset '{dataset}' has {ds.ndim} axes, got dimensions {dims}")
    for axis, name in enumerate(dims):
        ds.dims[axis].attach_scale(group[name])


def number(group: h5py.Group, order: tuple[str, ...]) -> None:
    """Record the dimensions' order (netCDF-4's _Netcdf4Dimid), so readers list them so."""
    for k, name in enumerate(order):
        if name in group:
            group[name].attrs["_Netcdf4Dimid"] = np.int32(k)
