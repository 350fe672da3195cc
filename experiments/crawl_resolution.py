"""Does the crawl along the body's wall converge with the wake's resolution?

On the default 2D wake (20 cells/D, 0.05 D grid) 12% of the default map's targets are
reached only by crawling round the cylinder within a quarter grid step of its wall, where the
interpolated stream is slower than the swimmer (docs/reachability.md). Whether a real
swimmer could do that depends on the boundary layer, about one grid step thick there. This
solves the default map (the front at refine 3 from the case start (4.34, -2.65) released at
phase 0, to --max-time D/U, the reach_start grid of 200 x 100 targets) on each wake given,
with the body's wall where the swimmers have it and moved out by each of --offsets (D, the
same lengths on every wake), and measures for each wake:

- the crawl: the targets reachable on the swimmers' wall that a wall moved out loses or
  delays by more than 0.25 D/U;
- the certificates: the optimal paths flown through the swimmers' plant, and the share of
  the crawl's targets and of the others they reach;
- the crawl's layer: by angle round the body's lower half, how close to the wall a swimmer
  must keep to make way along it towards the upstream stagnation point, against the stream
  and without drifting off, at every time of a shedding period, and the speed it makes on
  the wall (crawl_layer);
- against the first wake, at the targets both reach: the share within 0.25 D/U, over the
  first wake's crawl and over the rest.

Prints the JSON and writes results/crawl_resolution/summary.json and crawl_resolution.png
(--no-slip: on the wakes with no-slip ghosts inside the wall, in
results/crawl_resolution_no_slip/).

    taichinav wake generate --dim 2 --resolution 40 --out-spacing 0.025 \\
        --out data/wakes/cylinder2d_re300_n40.h5          # the finer wake: 12 min here
    python experiments/crawl_resolution.py                # both wakes: about 3 minutes
    python experiments/crawl_resolution.py --no-slip      # the same with a no-slip wall
"""

import argparse
import json
from pathlib import Path

import numpy as np

from taichinav.analysis.wall_crawl import speed_along_wall
from taichinav.backend.runtime import init
from taichinav.provenance import cpu_model

START = (4.34, -2.65)
BOUNDS = (0.9, 0.2)
RADIUS = 1 / 3
WAKES = ("data/wakes/cylinder2d_re300.h5", "data/wakes/cylinder2d_re300_n40.h5")
TOLERANCE = 0.25  # D/U
CERTIFY_DT = 0.05  # D/U: the plant's step the certificates fly


def targets_grid():
    """The reach_start grid: 200 x 100 targets over x in [-2, 12], y in [-4, 4]."""
    X, Y = np.meshgrid(np.linspace(-2, 12, 200), np.linspace(-4, 4, 100), indexing="ij")
    return X, Y, np.c_[X.ravel(), Y.ravel()]


def crawl_layer(field, release, period):
    """How close to the wall a swimmer must keep to crawl round the body's lower half towards
    the upstream stagnation point, by angle psi from it (psi = 0 at (-0.5, 0), 90 degrees at
    (0, -0.5)): the largest distance from the wall within which, at every distance and at
    every time of one shedding period from the release, it can make way along the wall
    without drifting off it (speed_along_wall > 0), and the speed it makes on the wall itself
    (the least over the period). A layer of 0 means even the wall is impassable at some
    time; None, that the whole 0.05 D sampled is passable."""
    psi = np.radians(np.arange(2.5, 117.5, 2.5))
    d = np.linspace(0.0, 0.05, 201)
    times = release + np.linspace(0.0, period, 24, endpoint=False)
    P, Dd = np.meshgrid(psi, d, indexing="ij")
    r = 0.5 + Dd
    pts = np.ascontiguousarray(np.c_[(-r * np.cos(P)).ravel(), (-r * np.sin(P)).ravel()],
                               np.float32)
    tangent = np.c_[-np.sin(P).ravel(), np.cos(P).ravel()]  # towards the stagnation point
    normal = np.c_[-np.cos(P).ravel(), -np.sin(P).ravel()]  # out of the body
    worst = np.full(len(pts), np.inf)
    for t in times:
        v = np.zeros((len(pts), 2), np.float32)
        flags = np.zeros(len(pts), np.int32)
        field.probe(pts, np.full(len(pts), t, np.float32), v, flags)
        worst = np.minimum(worst, speed_along_wall(v, tangent, normal, BOUNDS))
    worst = worst.reshape(P.shape)
    layer = []
    for k in range(len(psi)):
        blocked = np.flatnonzero(worst[k] <= 0.0)
        layer.append(float(d[blocked[0]]) if len(blocked) else None)
    return {"psi_degrees": np.degrees(psi).round(1).tolist(), "layer": layer,
            "speed_on_wall": worst[:, 0].round(4).tolist(),
            "thinnest": min((v for v in layer if v is not None), default=None)}


def solve_wake(path, offsets, max_time, no_slip=False):
    """The default map on one wake at each wall offset that fits within its grid step (with
    no_slip, on the wake with its no-slip ghosts: Wake.no_slip)."""
    from taichinav.limit.certificates import certify_front
    from taichinav.limit.front import front_solver
    from taichinav.limit.settings import LimitSettings
    from taichinav.navigation.field import to_device
    from taichinav.navigation.run_loop import load_wake_cached
    from taichinav.navigation.scenarios import phase_origin, shedding_period

    wake = load_wake_cached(path)[0]
    if no_slip:
        wake = wake.no_slip()
    field = to_device(wake)
    release = phase_origin(wake)
    h = float(wake.spacing[0])
    _, _, targets = targets_grid()
    t, seconds = {}, {}
    radii = (RADIUS, 0.7 * RADIUS, 0.4 * RADIUS)  # the certificates' disks, as a map's
    for off in offsets:
        if off > h + 1e-12:
            continue
        fs = front_solver(field, BOUNDS, LimitSettings(refine=3), RADIUS, off)
        fs.from_start(np.asarray(START), release, 0.2, targets[:10], radii)  # compile
        fa = fs.from_start(np.asarray(START), release, max_time, targets, radii,
                           progress=True, keep_every=CERTIFY_DT if off == 0.0 else None)
        t[off] = np.where(fa.t_star[0] <= max_time, fa.t_star[0], np.inf)
        seconds[off] = fa.wall_seconds
        if off == 0.0:  # the flights through the plant, on the swimmers' own wall
            flown = certify_front(fs, fa, field, targets, BOUNDS, RADIUS, CERTIFY_DT,
                                  t_star=t[off]).nav_time
        print(f"{Path(path).name}: wall {off:g} D out, {np.isfinite(t[off]).sum()} reachable, "
              f"{fa.wall_seconds:.1f} s", flush=True)
    period = shedding_period(wake)
    return {"wake": str(path), "grid_step": h, "release": release, "period": period,
            "t": t, "flown": flown, "seconds": seconds,
            "layer": crawl_layer(field, release, period)}


def crawl(t, off):
    """The targets reachable on the swimmers' wall that a wall `off` out loses or delays by
    more than TOLERANCE."""
    own, moved = t[0.0], t[off]
    lost = np.isfinite(own) & ~np.isfinite(moved)
    late = np.isfinite(own) & np.isfinite(moved) & (moved - own > TOLERANCE)
    return lost | late


def certified(t_star, flown, crawl_mask):
    """Of the reached targets, and of those in the crawl and out of it, the share a flight
    through the plant reaches (within max_time), how many flights beat T* by more than
    the tolerance (a limit must have none), and how much later than T* the crawl's arrive
    (median, 90th percentile, D/U)."""
    reached = np.isfinite(t_star) & (t_star > 0)
    arrived = np.isfinite(flown)
    share = {name: float(arrived[reached & m].mean()) if (reached & m).any() else None
             for name, m in (("reached", reached), ("crawl", crawl_mask),
                             ("not_crawl", ~crawl_mask))}
    late = (flown - t_star)[reached & arrived & crawl_mask]  # how much later than T*
    lag = ({"median": float(np.median(late)), "p90": float(np.percentile(late, 90))}
           if len(late) else None)
    return {"share": share, "beat_by_0.25": int((flown < t_star - TOLERANCE).sum()),
            "crawl_late_by": lag}


def within(a, b, mask):
    """The share of the targets in mask that both a and b reach within TOLERANCE, and how
    many those are."""
    both = mask & np.isfinite(a) & np.isfinite(b)
    if not both.any():
        return {"targets_both_reach": 0, "within_0.25": None}
    return {"targets_both_reach": int(both.sum()),
            "within_0.25": float((np.abs(a - b)[both] <= TOLERANCE).mean()),
            "reachable_agree": float((np.isfinite(a) == np.isfinite(b))[mask].mean())}


def figure(runs, offsets, dest):
    """The crawl's layer by angle and each wake's crawl on the map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    X, Y, _ = targets_grid()
    fig, axes = plt.subplots(1, 2 + len(runs), figsize=(4.6 * (2 + len(runs)), 4.4))
    for run, color in zip(runs, ("tab:blue", "tab:red", "tab:green")):
        lay = run["layer"]
        label = f"{Path(run['wake']).name} (grid {run['grid_step']:g} D)"
        layer = np.array([np.nan if x is None else x for x in lay["layer"]])
        axes[0].plot(lay["psi_degrees"], layer, color=color, label=label)
        axes[1].plot(lay["psi_degrees"], lay["speed_on_wall"], color=color, label=label)
    psi = np.radians(np.asarray(runs[0]["layer"]["psi_degrees"]))
    # on a no-slip wall the stream is 0: the swimmer makes the box's extent along the wall
    extent = np.minimum(BOUNDS[0] / np.maximum(np.sin(psi), 1e-9),
                        BOUNDS[1] / np.maximum(np.cos(psi), 1e-9))
    axes[1].plot(np.degrees(psi), extent, color="k", lw=0.8, label="on a no-slip wall")
    for o in offsets[1:]:
        axes[0].axhline(o, color="k", lw=0.7, ls=":")
    axes[0].set_ylim(0, 0.03)
    axes[0].set_ylabel("the layer a swimmer can crawl in (D)")
    axes[0].set_title("how close to the wall the crawl keeps (worst time of a period;\n"
                      "dotted: the walls moved out)", fontsize=8)
    axes[1].set_ylim(0, 0.5)
    axes[1].set_ylabel("speed along the wall, on it (U)")
    axes[1].set_title("the crawl's speed on the wall (worst time of a period)", fontsize=8)
    for ax in axes[:2]:
        ax.set_xlim(0, 90)
        ax.set_xlabel("angle from the upstream stagnation point, lower half (degrees)")
        ax.legend(fontsize=7)
    off = max(o for o in offsets if all(o in r["t"] for r in runs))
    for ax, run in zip(axes[2:], runs):
        t = run["t"]
        own = np.where(np.isfinite(t[0.0]), t[0.0], np.nan).reshape(X.shape)
        c = crawl(t, off).reshape(X.shape)
        ax.pcolormesh(X, Y, own, cmap="viridis", shading="nearest")
        ax.contourf(X, Y, c.astype(float), levels=[0.5, 1.5], colors="none", hatches=["////"])
        ax.contour(X, Y, c.astype(float), levels=[0.5], colors="w", linewidths=0.8)
        ax.add_patch(plt.Circle((0, 0), 0.5, color="0.4"))
        ax.plot(*START, "r*", ms=10)
        ax.set_aspect("equal")
        ax.set_title(f"{Path(run['wake']).name}: T* (colour); hatched: lost or later by\n"
                     f"more than {TOLERANCE} D/U with the wall {off:g} D out "
                     f"({int(c.sum())} targets)", fontsize=8)
    fig.tight_layout()
    fig.savefig(dest, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("wakes", nargs="*", default=list(WAKES),
                   help="2D wake files, the first the one the others are set against "
                        "(default: the default 2D wake and the 40 cells/D wake)")
    p.add_argument("--offsets", type=float, nargs="+", default=[0.00625, 0.0125],
                   help="D: how far the wall is moved out (0.00625 0.0125: a quarter step "
                        "of the finer and of the default wake)")
    p.add_argument("--max-time", type=float, default=40.0, help="D/U after release (40)")
    p.add_argument("--no-slip", action="store_true",
                   help="on the wakes with ghost velocities inside the wall that make the "
                        "field vanish on it (taichinav.wake.wall.no_slip_ghosts); results in "
                        "results/crawl_resolution_no_slip/")
    a = p.parse_args(argv)
    missing = [w for w in a.wakes if not Path(w).exists()]
    if missing:
        raise SystemExit(f"no wake file {missing[0]}; the module docstring gives the command "
                         f"that makes it")
    init("cpu")
    offsets = [0.0] + sorted(set(a.offsets))
    runs = [solve_wake(w, offsets, a.max_time, a.no_slip) for w in a.wakes]
    first = runs[0]
    out = {"what": "the default 2D map's crawl along the wall on wakes of two resolutions",
           "start": START, "bounds": BOUNDS, "max_time": a.max_time, "tolerance": TOLERANCE,
           "no_slip_ghosts": a.no_slip, "cpu": cpu_model(), "wakes": []}
    for run in runs:
        t = run["t"]
        w = {"wake": run["wake"], "grid_step": run["grid_step"], "release": run["release"],
             "reachable": int(np.isfinite(t[0.0]).sum()),
             "solve_seconds": {f"{k:g}": v for k, v in run["seconds"].items()},
             "crawl_layer_thinnest": run["layer"]["thinnest"],
             "crawl_layer_by_angle": dict(zip(run["layer"]["psi_degrees"],
                                              run["layer"]["layer"])),
             "crawl_speed_on_wall_by_angle": dict(zip(run["layer"]["psi_degrees"],
                                                      run["layer"]["speed_on_wall"])),
             "crawl": {f"{o:g}": int(crawl(t, o).sum()) for o in offsets[1:] if o in t},
             "certified": certified(t[0.0], run["flown"],
                                    crawl(t, max(o for o in offsets if o in t)))}
        if run is not first and all(o in t and o in first["t"] for o in offsets[1:2]):
            ref = first["t"][0.0]
            c = crawl(first["t"], max(o for o in offsets if o in first["t"]))
            settled = np.isfinite(ref) & ~c
            w["against_first"] = {"crawl_of_first": within(t[0.0], ref, c),
                                  "settled_of_first": within(t[0.0], ref, settled),
                                  "all": within(t[0.0], ref, np.ones_like(c))}
        out["wakes"].append(w)
    dest = Path("results") / ("crawl_resolution" + ("_no_slip" if a.no_slip else ""))
    dest.mkdir(parents=True, exist_ok=True)
    figure(runs, offsets, dest / "crawl_resolution.png")
    (dest / "summary.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
