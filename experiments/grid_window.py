"""Does the 3D navigation file's 0.1 D grid change what the swimmers do, against 0.05 D?

The 3D files hold the wake every 0.1 D. This takes a window of the 20 cells/D wake written
at 0.05 D, the lattice's own spacing (one `wake generate` run from the wake's kept state; the
docstring of main gives it), and from it the same window at 0.1 D and 0.2 D (every second and
every fourth node, the same snapshots and attributes, so every run releases its swimmers at
the same times). It reports:

* that the window's 0.1 D nodes are the navigation file's own (the same run, so they agree to
  the float16 rounding of the record);
* the interpolation error: the trilinear field of the 0.1 D and the 0.2 D nodes against the
  0.05 D values at the fluid nodes the coarse grid does not hold (rms and 99th percentile of
  |delta v|, in U);
* the wake crossing's pairs (start y < 0, target y > 0, released at phase 0) flown for
  --max-time D/U on each spacing, 0.1 D and 0.2 D each against 0.05 D: outcome changes, the
  median |delta N_T| where both reach, and how far each swimmer ends up from its twin on the
  0.05 D grid along the way.

The window holds 10 D/U, so the flights are short; what a 0.1 D grid does over a whole
crossing (40 D/U) is bounded by experiments/grid_spacing.py, which coarsens the whole file
from 0.1 to 0.2 D: if 0.1 D departs from 0.05 D far less than 0.2 D does on the window, the
whole-file check bounds it.

    python experiments/grid_window.py     # results/grid_window/summary.json
"""

import argparse
import json
from pathlib import Path

import numpy as np
from grid_spacing import coarsened  # the script's own folder is on the path

from taichinav import config
from taichinav.navigation.results import read_results
from taichinav.navigation.run_loop import run_experiment
from taichinav.paths import data_dir
from taichinav.wake.file import read_wake

WINDOW = data_dir() / "wakes" / "cylinder3d_re300_n20_w005.h5"
FULL = data_dir() / "wakes" / "cylinder3d_re300_n20.h5"
MAKE = ("taichinav wake generate --dim 3 --resolution 20 --spinup 1 --record 10 "
        "--region 0 8 -3 3 --out-spacing 0.05 "
        "--initial-state data/wakes/cylinder3d_re300_n20_state.npz "
        f"--out {WINDOW}")


def against_full(win) -> float:
    """Largest |delta v| (U) between the window's 0.1 D nodes and the navigation file's
    nodes at the same places and times."""
    import h5py

    with h5py.File(FULL, "r") as f:
        x, y, t = f["x"][:], f["y"][:], f["t"][:]
        ix = np.searchsorted(x, win.x[0] - 1e-6)
        iy = np.searchsorted(y, win.y[0] - 1e-6)
        it = np.searchsorted(t, win.t[0] - 1e-6)
        nx, ny, nt = len(win.x[::2]), len(win.y[::2]), len(win.t)
        if not (np.allclose(x[ix:ix + nx], win.x[::2], atol=1e-4)
                and np.allclose(y[iy:iy + ny], win.y[::2], atol=1e-4)
                and np.allclose(t[it:it + nt], win.t, atol=1e-4)):
            raise SystemExit("the window's 0.1 D nodes or snapshots are not the file's")
        worst = 0.0
        for k in range(0, nt, 50):
            a = f["velocity"][it + k, ix:ix + nx, iy:iy + ny].astype(np.float32)
            b = win.velocity[k, ::2, ::2, ::2].astype(np.float32)
            worst = max(worst, float(np.abs(a - b).max()))
    return worst


def interpolation_error(win, k: int, every_snapshot: int = 20) -> dict:
    """Trilinear interpolation from every k-th node to every node, at the fluid nodes the
    coarse grid does not hold: |delta v| (U) rms and 99th percentile."""
    from scipy.interpolate import RegularGridInterpolator

    fluid = np.ones(win.velocity.shape[1:4], bool) if win.solid is None else ~win.solid.astype(
        bool)
    on_coarse = np.zeros_like(fluid)
    on_coarse[::k, ::k, ::k] = True
    # the coarse grid's x and y end on a node; past its last node nothing is interpolated
    nx, ny = (len(win.x) - 1) // k * k + 1, (len(win.y) - 1) // k * k + 1
    keep = fluid & ~on_coarse
    keep[nx:], keep[:, ny:] = False, False
    pts = np.stack(np.meshgrid(win.x, win.y, win.z, indexing="ij"), -1)[keep]
    span = float(win.z[1] - win.z[0]) * len(win.z)
    zc = np.append(win.z[::k], span)  # the periodic span closes on its first plane
    errs = []
    for s in range(0, len(win.t), every_snapshot):
        v = win.velocity[s].astype(np.float32)
        coarse = v[:nx:k, :ny:k, ::k]
        coarse = np.concatenate([coarse, coarse[:, :, :1]], 2)
        d = []
        for c in range(3):
            f = RegularGridInterpolator((win.x[:nx:k], win.y[:ny:k], zc), coarse[..., c])
            d.append(f(pts) - v[keep][:, c])
        errs.append(np.sqrt(np.sum(np.square(d), 0)))
    e = np.concatenate(errs)
    return {"spacing": round(float(win.x[k] - win.x[0]), 6), "nodes": int(keep.sum()),
            "snapshots": len(errs), "rms": float(np.sqrt(np.mean(e ** 2))),
            "p99": float(np.quantile(e, 0.99)), "max": float(e.max())}


def flights(files: dict, max_time: float, count: int, out: Path) -> dict:
    cfg = config.load(Path(__file__).parent / "crossing.toml")
    cfg = cfg.replace(scenarios={"count": count, "phases": 1},
                      swimmer={"max_time": max_time})
    runs = {}
    for name, path in files.items():
        c = cfg.replace(name=f"grid_window_{name}",
                        wake={"source": "file", "path": str(path), "dim": 3})
        run_experiment(c, out / f"{name}.h5", resume=True, progress=True, wake=path)
        runs[name] = read_results(out / f"{name}.h5")
    ref = runs["0.05"]
    rows = {}
    for name, r in runs.items():
        ok, ok_ref = r.status == 1, ref.status == 1
        both = ok & ok_ref
        rows[name] = {"reached": int(ok.sum()), "swimmers": int(r.n),
                      "outcome_changes": int(np.sum(ok != ok_ref)),
                      "median_abs_delta_nt_both_reach": (
                          float(np.median(np.abs(r.nav_time[both] - ref.nav_time[both])))
                          if both.any() else None),
                      "p90_abs_delta_nt_both_reach": (
                          float(np.quantile(np.abs(r.nav_time[both] - ref.nav_time[both]), 0.9))
                          if both.any() else None),
                      "separation": separation(r, ref)}
    return rows


def separation(r, ref) -> list:
    """How far each swimmer is from its twin on the 0.05 D grid (D), at each saved time
    after release where both still fly (most of the misses leave the window or time out
    rather than arrive, so this sees every swimmer, not only the few that arrive)."""
    out = []
    t = np.asarray(r.time, float) if np.ndim(r.time) else None
    for k in range(1, r.trajectory.shape[1]):
        d = np.linalg.norm(r.trajectory[:, k] - ref.trajectory[:, k], axis=1)
        d = d[np.isfinite(d)]
        if len(d) < 20:
            break
        out.append({"time": None if t is None else float(t[k]), "swimmers": int(len(d)),
                    "median": float(np.median(d)), "p90": float(np.quantile(d, 0.9))})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-time", type=float, default=4.0,
                    help="D/U each swimmer has (the window holds 10 D/U; default 4)")
    ap.add_argument("--count", type=int, default=300, help="pairs (300)")
    args = ap.parse_args(argv)
    if not WINDOW.exists():
        raise SystemExit(f"no window file {WINDOW}: make it with\n  {MAKE}")
    out = Path("results") / "grid_window"
    out.mkdir(parents=True, exist_ok=True)
    win = read_wake(WINDOW)
    summary = {"window": str(WINDOW), "full": str(FULL),
               "x": [float(win.x[0]), float(win.x[-1])],
               "y": [float(win.y[0]), float(win.y[-1])],
               "t": [float(win.t[0]), float(win.t[-1])]}
    if FULL.exists():
        summary["max_abs_delta_v_against_the_file"] = against_full(win)
        print(json.dumps({"against the file": summary["max_abs_delta_v_against_the_file"]}))
    summary["interpolation"] = [interpolation_error(win, k) for k in (2, 4)]
    print(json.dumps({"interpolation": summary["interpolation"]}))
    del win
    files = {"0.05": WINDOW, "0.1": coarsened(WINDOW, 2), "0.2": coarsened(WINDOW, 4)}
    summary["max_time"] = args.max_time
    summary["flights"] = flights(files, args.max_time, args.count, out)
    print(json.dumps({"flights": summary["flights"]}))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {out / 'summary.json'}")


if __name__ == "__main__":
    main()
