"""Wake files: round trip, and every schema violation refused with one sentence."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from taichinav.wake import analytic
from taichinav.wake.file import Wake, WakeFormatError, read_wake, write_wake


def small_wake(dim=2, nt=3):
    x = np.linspace(0, 1, 5)
    y = np.linspace(-1, 1, 6)
    z = np.arange(4) * 0.25 if dim == 3 else None
    shape = (nt, 5, 6) + ((4,) if dim == 3 else ()) + (dim,)
    rng = np.random.default_rng(0)
    return Wake(x=x, y=y, z=z, t=np.arange(nt) * 0.1,
                velocity=rng.normal(size=shape).astype(np.float32), reynolds=100.0,
                span_periodic=dim == 3, source="test")


@pytest.mark.parametrize("dim", [2, 3])
def test_round_trip(tmp_path, dim):
    w = small_wake(dim)
    w.solid = np.zeros(w.velocity.shape[1:-1], np.uint8)
    w.diagnostics = {"time": np.arange(4.0), "cd": np.ones(4), "cl": np.zeros(4)}
    p = write_wake(tmp_path / "w.h5", w)
    r = read_wake(p)
    assert r.dim == dim and r.reynolds == 100.0 and r.span_periodic == (dim == 3)
    np.testing.assert_array_equal(r.velocity, w.velocity)
    np.testing.assert_array_equal(r.diagnostics["cd"], np.ones(4))
    assert r.source == "test"
    head = read_wake(p, load_velocity=False)
    assert head.velocity.shape == w.velocity.shape


def test_analytic_wakes_validate():
    for name in ("uniform", "rotation", "double_gyre", "abc"):
        analytic.build(name).validate(name)


def _write_raw(path, mutate):
    """Write a valid small file, then let `mutate(h5file)` break it."""
    write_wake(path, small_wake())
    with h5py.File(path, "r+") as f:
        mutate(f)
    return path


def _replace(name, data):
    def m(f):
        del f[name]
        f[name] = data
    return m


BAD = {
    "missing velocity": (lambda f: f.__delitem__("velocity"), "'velocity' is missing"),
    "missing x": (lambda f: f.__delitem__("x"), "'x' is missing"),
    "wrong shape": (_replace("velocity", np.zeros((3, 5, 7, 2), np.float32)), "has shape"),
    "wrong components": (_replace("velocity", np.zeros((3, 5, 6, 3), np.float32)), "has shape"),
    "non-uniform axis": (_replace("x", np.array([0, 0.1, 0.3, 0.6, 1.0])), "not uniform"),
    "non-increasing axis": (_replace("y", np.linspace(1, -1, 6)), "not strictly increasing"),
    "non-increasing time": (_replace("t", np.array([0.0, 0.2, 0.1])), "not strictly increasing"),
    "nan in axis": (_replace("x", np.array([0, np.nan, 0.5, 0.75, 1.0])), "NaN or Inf"),
    "nan in velocity": (_replace("velocity", np.full((3, 5, 6, 2), np.nan, np.float32)),
                        "NaN or Inf"),
    "inf in velocity": (_replace("velocity", np.full((3, 5, 6, 2), np.inf, np.float32)),
                        "NaN or Inf"),
    "float64 velocity": (_replace("velocity", np.zeros((3, 5, 6, 2))), "dtype"),
    "unknown version": (lambda f: f.attrs.__setitem__("version", 7), "unknown wake file version"),
    "wrong format": (lambda f: f.attrs.__setitem__("format", "other"), "attribute 'format'"),
    "wrong dim": (lambda f: f.attrs.__setitem__("dim", 4), "attribute 'dim'"),
    "dim 3 without z": (lambda f: f.attrs.__setitem__("dim", 3), "'z' is missing"),
    "bad period": (lambda f: (f.attrs.__setitem__("time_periodic", True),
                              f.attrs.__setitem__("period", 5.0)), "does not match"),
    "solid shape": (lambda f: f.__setitem__("solid", np.zeros((4, 4), np.uint8)), "'solid'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_refused(tmp_path, case):
    mutate, needle = BAD[case]
    p = _write_raw(tmp_path / "bad.h5", mutate)
    with pytest.raises(WakeFormatError) as e:
        read_wake(p)
    msg = str(e.value)
    assert str(p) in msg and needle in msg and "\n" not in msg


def test_not_hdf5(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_text("not hdf5")
    with pytest.raises(WakeFormatError, match="not a readable HDF5"):
        read_wake(p)


def test_write_refuses_nan_and_leaves_nothing(tmp_path):
    w = small_wake()
    w.velocity[1, 2, 3, 0] = np.nan
    with pytest.raises(WakeFormatError, match="snapshot 1"):
        write_wake(tmp_path / "w.h5", w)
    assert list(tmp_path.iterdir()) == []


def test_cli_info_bad_file_exits_2_without_traceback(tmp_path):
    p = _write_raw(tmp_path / "bad.h5", _replace("x", np.array([0, 0.1, 0.3, 0.6, 1.0])))
    r = subprocess.run([sys.executable, "-m", "taichinav", "wake", "info", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "not uniform" in r.stderr


def test_cli_info_good_file(tmp_path):
    p = write_wake(tmp_path / "g.h5", small_wake(3))
    r = subprocess.run([sys.executable, "-m", "taichinav", "wake", "info", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "3D wake" in r.stdout and "span periodic: True" in r.stdout
    assert "velocity finite in all" in r.stdout
    # a NaN that slipped into the file (not through write_wake) fails the validation
    import h5py

    with h5py.File(p, "r+") as f:
        f["velocity"][-1, 0, 0, 0, 1] = np.nan
    r = subprocess.run([sys.executable, "-m", "taichinav", "wake", "info", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"contains NaN or Inf (first in snapshot {len(small_wake(3).t) - 1})" in r.stderr
