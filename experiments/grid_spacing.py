"""Does the navigation file's grid spacing change the conclusions?

The 3D navigation files hold the wake every 0.1 D, the 2D ones every 0.05 D. This runs the
wake crossing (experiments/crossing.toml: 60 pairs x 5 phases) on one wake file and on the
same wake with every other node kept (twice the spacing, the same snapshots), and the
crossing in the other dimension's default wake, then prints and writes
results/grid_spacing_<stem>/summary.json: for each spacing the success, the median N_T,
how many scenarios change outcome and the median |delta N_T| where both reach, and the
2D-against-3D comparison (3D's lead in success, in median N_T, 2D's pair-by-pair lead, each
with its 95% interval) on each.

    python experiments/grid_spacing.py                     # the default 2D wake: 0.05 and 0.1 D
    python experiments/grid_spacing.py --wake data/wakes/cylinder3d_re300_n20.h5   # 0.1, 0.2 D
"""

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from taichinav import config
from taichinav.analysis import metrics
from taichinav.navigation.navigator import load_wake_cached
from taichinav.navigation.results import read_results
from taichinav.navigation.run_loop import run_experiment
from taichinav.navigation.scenarios import shedding_period
from taichinav.paths import data_dir
from taichinav.wake.file import read_wake
from taichinav.wake.resolve import wake_file


def coarsened(src: Path, k: int = 2) -> Path:
    """The wake of src with every k-th node along each axis, the same snapshots and
    attributes (cached beside the others; experiments/grid_window.py uses it too)."""
    dst = data_dir() / "wakes" / f"{src.stem}_every{k}{src.suffix}"
    if dst.exists() and dst.stat().st_mtime >= src.stat().st_mtime:
        return dst
    w = read_wake(src)
    sl = (slice(None, None, k),) * w.dim
    c = dataclasses.replace(
        w, x=w.x[::k], y=w.y[::k], z=None if w.z is None else w.z[::k],
        velocity=np.ascontiguousarray(w.velocity[(slice(None), *sl)]),
        solid=None if w.solid is None else np.ascontiguousarray(w.solid[sl]),
        source=f"{w.source}; every {k}th node of {src.name}", path=None)
    c.save(dst)
    return dst


def crossing(cfg, wake: Path, dim: int, out: Path):
    c = cfg.replace(name=f"crossing_{out.stem}",
                    wake={"source": "file", "path": str(wake), "dim": dim})
    run_experiment(c, out, resume=True, progress=True, wake=wake)
    return read_results(out)


def against(ref, r) -> dict:
    """How a run on the coarser grid differs from the one on the finer, scenario by
    scenario (the same rows)."""
    ok, ok_ref = r.status == 1, ref.status == 1
    both = ok & ok_ref
    return {"outcome_changes": int(np.sum(ok != ok_ref)),
            "median_abs_delta_nt_both_reach": (
                float(np.median(np.abs(r.nav_time[both] - ref.nav_time[both])))
                if both.any() else None)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wake", type=Path, default=None,
                    help="a wake file (default: the default 2D wake)")
    args = ap.parse_args(argv)
    cfg = config.load(Path(__file__).parent / "crossing.toml")
    src = args.wake or wake_file(cfg.replace(wake={"dim": 2}).wake)
    wake = read_wake(src, load_velocity=False)
    dim, other = wake.dim, 5 - wake.dim
    out = Path("results") / f"grid_spacing_{src.stem}"
    out.mkdir(parents=True, exist_ok=True)
    files = {"fine": src, "coarse": coarsened(src)}
    runs = {k: crossing(cfg, f, dim, out / f"{k}.h5") for k, f in files.items()}
    base = wake_file(cfg.replace(wake={"dim": other}).wake)
    other_run = crossing(cfg, base, other, out / f"default_{other}d.h5")
    # the 3D wake's period, as the studies use (cached: the run has read it)
    period = shedding_period(load_wake_cached(base if other == 3 else src)[0])
    rows = {}
    for name, r in runs.items():
        r2, r3 = (r, other_run) if dim == 2 else (other_run, r)
        c = metrics.compare_2d_3d(r2, r3, period=period)
        ok = r.status == 1
        rows[name] = {
            "spacing": round(float(read_wake(files[name], load_velocity=False).spacing[0]), 6),
            "success": float(ok.mean()),
            "nav_time_median": float(np.median(r.nav_time[ok])) if ok.any() else None,
            **({} if name == "fine" else against(runs["fine"], r)),
            **{k: c.get(k) for k in ("success_3d_minus_2d", "success_3d_minus_2d_ci",
                                     "nav_time_median_reached_3d_minus_2d",
                                     "nav_time_median_reached_3d_minus_2d_ci",
                                     "faster_2d_fraction", "faster_2d_fraction_ci")}}
        print(json.dumps({name: rows[name]}))
    summary = {"wake": str(src), "dim": dim, "against": str(base), "rows": rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {out / 'summary.json'}")


if __name__ == "__main__":
    main()
