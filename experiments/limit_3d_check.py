"""How converged is the 3D time-optimal limit on the 3D navigation grid?

The 3D limit is the level set on the 3D wake's own 0.1 D grid (refine 1); a solve twice
finer costs 16 times as much on the whole field (about half an hour here). This solves a
window of the default 3D wake around the case start (x 1..12, y -4..1, the whole span) at
refine 0.5, 1 and 2 (and --reference, if finer) from the case start (4.34, -2.65, 1.0)
released at phase 0, to --max-time D/U, and the whole field at refine 1 beside them (to show
the window changes nothing inside it; not when the window is the whole field). On the
window's nodes at least --margin D from its cut sides, each coarser solve against the
reference: the shares of the targets both reach within 0.25 D/U and off by more than 1 D/U,
reachable-or-not agreement, and the wall times. Prints the JSON and writes
results/limit_3d_check_<max time>[_ref<reference>]/summary.json.

    python experiments/limit_3d_check.py                   # 8 D/U, about 5 minutes here
    python experiments/limit_3d_check.py --reference 4     # against refine 4: about an hour
    python experiments/limit_3d_check.py --max-time 20 --window -2 12 -4 4   # whole field
    python experiments/limit_3d_check.py --front    # the 3D front (limit.front3d) beside

With --front the 3D front solves the same window at refine 0.5 and 1 (its gaps 0.2 and 0.1
D), measured against the level set's reference and the front at refine 1 against its own
refine 0.5 (the error check a map would make).
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from taichinav.backend.runtime import init
from taichinav.provenance import cpu_model

START = (4.34, -2.65, 1.0)
WINDOW = ((1.0, 12.0), (-4.0, 1.0))


def window(wake, box, t_end):
    """The wake inside the x-y box (every z) with the snapshots up to t_end."""
    ix = (wake.x >= box[0][0] - 1e-9) & (wake.x <= box[0][1] + 1e-9)
    iy = (wake.y >= box[1][0] - 1e-9) & (wake.y <= box[1][1] + 1e-9)
    it = wake.t <= t_end + 2 * wake.dt
    solid = None if wake.solid is None else wake.solid[ix][:, iy]
    return dataclasses.replace(wake, x=wake.x[ix], y=wake.y[iy], t=wake.t[it],
                               velocity=wake.velocity[it][:, ix][:, :, iy], solid=solid,
                               time_periodic=False, period=None, path=None)


def against(t, ref, max_time):
    """One solve's T* against the reference's at the same targets."""
    t = np.where(t <= max_time, t, np.inf)
    ref = np.where(ref <= max_time, ref, np.inf)
    both = np.isfinite(t) & np.isfinite(ref)
    signed = (t - ref)[both]
    d = np.abs(signed)
    return {"targets_both_reach": int(both.sum()),
            "median_diff": float(np.median(signed)) if both.any() else None,
            "earlier_by_0.25": float((signed < -0.25).mean()) if both.any() else None,
            "later_by_0.25": float((signed > 0.25).mean()) if both.any() else None,
            "within_0.25": float((d <= 0.25).mean()) if both.any() else None,
            "off_by_1": float((d > 1.0).mean()) if both.any() else None,
            "p99_abs_diff": float(np.percentile(d, 99)) if both.any() else None,
            "reachable_agree": float((np.isfinite(t) == np.isfinite(ref)).mean())}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--max-time", type=float, default=8.0, help="D/U after release (8)")
    p.add_argument("--margin", type=float, default=1.0,
                   help="D: targets this far inside the window's cut sides (1)")
    p.add_argument("--window", type=float, nargs=4, default=[*WINDOW[0], *WINDOW[1]],
                   metavar=("X0", "X1", "Y0", "Y1"),
                   help="the window, D (default 1 12 -4 1; the field's own sides "
                        "-2 12 -4 4 solve the whole field, once per refinement)")
    p.add_argument("--reference", type=int, default=2, choices=(2, 4),
                   help="the refinement the others are measured against (2; 4 costs about 16 "
                        "times as much)")
    p.add_argument("--front", action="store_true",
                   help="also solve by 3D front tracking (taichinav.limit.front3d)")
    a = p.parse_args(argv)
    init("cpu")
    from taichinav.limit.hj import Limit
    from taichinav.limit.settings import LimitSettings
    from taichinav.navigation.field import to_device
    from taichinav.navigation.run_loop import load_wake_cached
    from taichinav.navigation.scenarios import phase_origin
    from taichinav.wake.defaults import default_wake

    wake = load_wake_cached(default_wake(3, 300.0, progress=True))[0]
    release = phase_origin(wake)
    box = ((a.window[0], a.window[1]), (a.window[2], a.window[3]))
    sub = window(wake, box, release + a.max_time)
    (x0, x1), (y0, y1) = box
    whole = sub.velocity.shape[1:3] == wake.velocity.shape[1:3]
    inner = ((sub.x[:, None] >= x0 + a.margin) & (sub.x[:, None] <= x1 - a.margin)
             & (sub.y[None, :] >= y0 + a.margin) & (sub.y[None, :] <= y1 - a.margin))
    X, Y, Z = np.meshgrid(sub.x, sub.y, sub.z, indexing="ij")
    sel = np.broadcast_to(inner[:, :, None], X.shape)
    targets = np.c_[X[sel], Y[sel], Z[sel]]
    bounds = (0.9, 0.2, 0.5)
    start = np.asarray(START)
    t, wall = {}, {}
    solves = [("window, refine 0.5", sub, 0.5), ("window, refine 1", sub, 1),
              ("window, refine 2", sub, 2)]
    if a.reference > 2:
        solves.append((f"window, refine {a.reference}", sub, a.reference))
    if not whole:
        solves.insert(0, ("whole field, refine 1", wake, 1))
    for name, w, refine in solves:
        lim = Limit(to_device(w), bounds, LimitSettings(refine=refine))
        lim.from_start(start, release, 0.3, 1 / 3)  # compile
        c = time.perf_counter()
        am = lim.from_start(start, release, a.max_time, 1 / 3, progress=True)
        wall[name] = time.perf_counter() - c
        t[name] = am.at(targets)
        print(f"{name}: {wall[name]:.1f} s", flush=True)
    front_cost = {}
    if a.front:
        from taichinav.limit.front3d import front3d_solver

        field = to_device(sub)
        for refine in (0.5, 1):
            name = f"window, front refine {refine:g}"
            fs = front3d_solver(field, bounds, LimitSettings(refine=refine), 1 / 3)
            fs.from_start(start, release, 0.3, targets[:1], 1 / 3)  # compile
            fa = fs.from_start(start, release, a.max_time, targets, 1 / 3, progress=True)
            wall[name], t[name] = fa.wall_seconds, fa.t_star
            front_cost[name] = {"vertices_max": fa.vertices_max, "saturated": fa.saturated,
                                "vertex_steps_per_s": fa.vertex_steps / fa.wall_seconds}
            print(f"{name}: {wall[name]:.1f} s, {fa.vertices_max} vertices"
                  + (" (saturated)" if fa.saturated else ""), flush=True)
    ref_name = f"window, refine {a.reference}"
    ref = t[ref_name]
    out = {"what": f"3D forward limit (level set; with --front the 3D front beside): coarser "
                   f"solves against the level set at refine "
                   f"{a.reference} on a window",
           "wake": str(wake.path), "start": START, "release": release, "window": box,
           "margin": a.margin, "max_time": a.max_time, "targets": len(targets),
           "wall_seconds": wall, "cpu": cpu_model(),
           f"against_refine_{a.reference}": {k: against(v, ref, a.max_time)
                                             for k, v in t.items() if k != ref_name},
           }
    if a.front:
        out["front_cost"] = front_cost
        out["front_refine_1_against_its_refine_0.5"] = against(
            t["window, front refine 1"], t["window, front refine 0.5"], a.max_time)
        out["front_refine_1_against_level_set_refine_1"] = against(
            t["window, front refine 1"], t["window, refine 1"], a.max_time)
    if not whole:
        out["window_against_whole_field_at_refine_1"] = against(
            t["window, refine 1"], t["whole field, refine 1"], a.max_time)
    tag = ("" if a.reference == 2 else f"_ref{a.reference}") + ("_front" if a.front else "")
    dest = Path("results") / f"limit_3d_check_{a.max_time:g}{tag}"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "summary.json").write_text(json.dumps(out, indent=1))
    np.savez_compressed(dest / "t_star.npz", targets=targets,
                        **{k.replace(", ", "_").replace(" ", "_"): v for k, v in t.items()})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
