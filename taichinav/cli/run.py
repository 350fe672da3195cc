"""The commands of one results file: run (navigate a config into it), summary and view
(read it back)."""

from __future__ import annotations

from pathlib import Path

from .options import ARCH_HELP, batch_override, ray_flags


def _cmd_run(args) -> int:
    from .. import api

    cfg = api.Experiment.from_toml(args.config) if args.config else api.Experiment.default()
    if args.seed is not None:
        cfg = cfg.replace(run={"seed": args.seed})
    cfg = batch_override(cfg, args)
    out = Path(args.out or cfg.run.output)
    # the built-in main job resumes its own file: running it again finishes or reprints it
    resume = args.resume or args.config is None
    res = api.run(cfg, out=out, resume=resume, progress=not args.quiet, arch=args.arch,
                  threads=args.threads, rerun=args.rerun, ray=args.ray, workers=args.workers,
                  ship_wake=args.ship_wake, ray_timeout=getattr(args, "ray_timeout", None))
    print(res.summary(title=f"{cfg.name}: {res.path}"))
    return 0


def _cmd_summary(args) -> int:
    from ..analysis import metrics as analysis
    from ..api import Results

    res = Results.open(args.results)
    title = str(args.results)
    runs = {}
    other = None
    if args.limit_from:
        other = Results.open(args.limit_from)
        runs[f"{Path(args.limit_from).stem}: {analysis.controller_label(other)}"] = other
        title += f" (T* from {args.limit_from})"
    shown = res if other is None else analysis.with_limit_of(res, other)
    runs = {f"{Path(args.results).stem}: {analysis.controller_label(shown)}": shown, **runs}
    if args.plot and shown.t_star is None:
        raise ValueError(f"{args.results} holds no T* to plot against: give --limit-from "
                         "a run on the same scenarios that solved the limit")
    print(res.summary(title=title, limit_from=other))
    if args.plot:
        from ..plots.limit import nav_time_against_limit

        print(f"figure: {nav_time_against_limit(runs, args.plot, title=title)}")
    return 0


def _cmd_view(args) -> int:
    from ..api import record

    info = record(args.results, rrd=args.rrd, spawn=args.spawn, wake=args.wake, arch=args.arch,
                  wake_frames=not args.no_wake, wake_every=args.wake_every,
                  mesh_every=args.mesh_every, mesh_step=args.mesh_step, slice_z=args.slice_z,
                  max_swimmers=args.max_swimmers, trail_time=args.trail_time,
                  **({} if args.max_trails is None else
                     {"max_trails": args.max_trails, "map_trails": args.max_trails}))
    if info["rrd"] and "classes" in info:  # a reachability map
        print(f"wrote {info['rrd']}: {info['bytes'] / 1e6:.1f} MB, a reachability map of "
              f"{info['groups']} phase(s), {info['trails']} trajectories, "
              + ("the limit's classes" if info["classes"] else "no limit file beside it")
              + f", {info['seconds']:.1f} s")
    elif info["rrd"]:
        print(f"wrote {info['rrd']}: {info['bytes'] / 1e6:.1f} MB, {info['swimmers']} swimmers, "
              f"{info['wake_frames']} wake frames"
              + (f", {info['mesh_frames']} Q-mesh frames (marching-cubes step "
                 f"{info['mesh_step']})" if info["mesh_frames"] else "")
              + f", {info['seconds']:.1f} s")
    return 0


def add_run_parser(sub) -> None:
    """The run command; summary and view come after the study commands in the help."""
    r = sub.add_parser("run", help="navigate the scenarios of an experiment config")
    r.add_argument("config", nargs="?", help="experiment TOML (default: the built-in wake "
                   "crossing in the default 2D wake)")
    r.add_argument("--out", metavar="FILE",
                   help="results file (default: the config's run.output)")
    r.add_argument("--resume", action="store_true",
                   help="finish an interrupted results file: run only the swimmers it lacks "
                   "(the built-in job always resumes)")
    r.add_argument("--arch", default="auto", choices=["auto", "cpu", "cuda", "vulkan"],
                   help=ARCH_HELP)
    r.add_argument("--seed", type=int, help="override run.seed, the seed of the controller's "
                   "sampling noise (a seed gives the same results whatever the thread count)")
    r.add_argument("--batch-size", type=int, default=None, metavar="N",
                   help="override run.batch_size: swimmers per batch, the results file is "
                   "written after each (results do not depend on it)")
    r.add_argument("--threads", type=int, default=None, metavar="N",
                   help="CPU threads (default: all cores, or 1 per Ray worker; results do not "
                   "depend on it)")
    r.add_argument("--rerun", nargs="?", const="spawn", default=None, metavar="FILE.rrd",
                   help="log to Rerun while running: a .rrd file, or spawn a viewer")
    r.add_argument("--quiet", action="store_true",
                   help="no progress bar (the summary is still printed)")
    ray_flags(r)
    r.set_defaults(func=_cmd_run)


def add_results_parsers(sub) -> None:
    """The summary and view commands."""
    s = sub.add_parser("summary", help="success fraction and N_T statistics of a results file")
    s.add_argument("results", help="a results file (HDF5) written by run, study or reach")
    s.add_argument("--limit-from", metavar="FILE",
                   help="put the run against the time-optimal limit (T*) of another results "
                   "file on the same scenarios, wake and bounds, e.g. a time-to-go run")
    s.add_argument("--plot", metavar="FILE.png",
                   help="draw N_T against T* row by row, and the share of the rows in reach "
                   "that arrived within each factor of T* (with --limit-from: both runs)")
    s.set_defaults(func=_cmd_summary)

    v = sub.add_parser("view", help="a Rerun recording of a results file (and its wake)")
    v.add_argument("results", help="a results file (HDF5) written by run, study or reach")
    v.add_argument("--rrd", metavar="FILE",
                   help="write the recording here (default: RESULTS with .rrd)")
    v.add_argument("--spawn", action="store_true",
                   help="open a Rerun viewer and stream the recording to it")
    v.add_argument("--wake", metavar="FILE",
                   help="the wake file, if it moved from the path in the results")
    v.add_argument("--no-wake", action="store_true",
                   help="swimmers and plots only: no vorticity or Q frames (small and fast)")
    v.add_argument("--wake-every", type=float, default=0.25, metavar="DT",
                   help="D/U between vorticity frames (default 0.25)")
    v.add_argument("--mesh-every", type=float, default=0.5, metavar="DT",
                   help="D/U between Q iso-surface frames, 3D only (default 0.5)")
    v.add_argument("--mesh-step", type=int, default=1, metavar="N",
                   help="marching-cubes step in grid nodes (default 1; 2: ~4x smaller meshes)")
    v.add_argument("--slice-z", type=float, default=None, metavar="Z",
                   help="z of the vorticity slice, D, 3D only (default: mid-span)")
    v.add_argument("--max-swimmers", type=int, default=5000, metavar="N",
                   help="draw at most this many swimmers (default 5000)")
    v.add_argument("--max-trails", type=int, default=None, metavar="N",
                   help="of the drawn swimmers, at most N leave a trail, the others are "
                   "points (default 500; a reachability map draws N paths per phase, "
                   "default 60)")
    v.add_argument("--trail-time", type=float, default=3.0, metavar="DT",
                   help="a trail shows the last DT D/U of its swimmer's path (default 3; 0: "
                   "the whole path so far)")
    v.add_argument("--arch", default="auto", choices=["auto", "cpu", "cuda", "vulkan"],
                   help="where vorticity and Q are computed (default auto: CUDA, then "
                   "Vulkan, then the CPU)")
    v.set_defaults(func=_cmd_view)
