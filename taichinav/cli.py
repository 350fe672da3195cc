"""taichinav: MPC navigation of point swimmers through 2D and 3D bluff-body wakes.

Bad input (config, wake file, results file, flags) prints one sentence and exits with 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import zipfile
from pathlib import Path

from . import __version__

ARCH_HELP = ("where Taichi runs: auto takes CUDA, then a Vulkan GPU, then the CPU, whichever "
             "starts first, never a software Vulkan driver such as lavapipe (default auto)")


def _cmd_run(args) -> int:
    from . import analysis, config
    from .navigate import RunError, run_experiment
    from .results import read_results

    cfg = config.load(args.config) if args.config else config.ExperimentConfig(
        name="default", run=config.RunConfig(output="results/default.h5")).validate()
    if args.seed is not None:
        cfg = cfg.replace(run={"seed": args.seed})
    cfg = _batch_override(cfg, args)
    out = Path(args.out or cfg.run.output)
    # the built-in main job resumes its own file: running it again finishes or reprints it
    resume = args.resume or args.config is None
    if out.exists() and not resume:  # before a recording is opened
        raise RunError(f"{out} already exists; pass --resume to finish it or choose --out")
    if args.rerun is not None and args.ray is not None:
        raise RunError("--rerun logs each step of a batch as it runs, which Ray workers do "
                       "not; run with --ray, then `taichinav view` the results file")
    from .cluster import pool_from_args

    logger = None
    if args.rerun is not None:
        from .rerun_log import LiveLogger

        logger = LiveLogger(cfg, target=args.rerun, results=out)
    try:
        pool = pool_from_args(args)
        try:
            path = run_experiment(cfg, out, resume=resume, progress=not args.quiet,
                                  arch=args.arch, threads=args.threads, logger=logger,
                                  pool=pool)
        finally:
            if pool is not None:
                pool.close()
    except BaseException:
        if logger is not None:
            logger.abort()
        raise
    if logger is not None:
        logger.close()
    print(analysis.format_summary(read_results(path), title=f"{cfg.name}: {path}"))
    return 0


def _print_study(summary: dict) -> None:
    import json

    from .stats import fmt_ci, format_compare

    print(f"study {summary['name']} ({summary['study']}):")
    for k, v in summary.items():
        if k in ("runs", "figures", "name", "study", "compare_2d_3d", "seeds", "robustness"):
            continue
        print(f"  {k}: {json.dumps(v, default=float)}")
    cmp_ = summary.get("compare_2d_3d")
    if cmp_ and "matched" not in cmp_:  # one comparison per controller
        for k, c in cmp_.items():
            print(f"  with {k}:")
            for line in format_compare(c):
                print(f"    {line}")
    elif cmp_:
        for line in format_compare(cmp_):
            print(f"  {line}")
    if "seeds" in summary:
        for line in _format_seeds(summary["seeds"]):
            print(f"  {line}")
    if "robustness" in summary:
        from .robustness import markdown

        print("  " + markdown(summary["robustness"]).replace("\n", "\n  "))
    for name, r in summary.get("runs", {}).items():
        med = r.get("nav_time_median")
        print(f"  run {name}: {r['reached']}/{r['n']} reached"
              + (f" = {100 * r['success']:.1f}% {fmt_ci(r.get('success_ci'), 1, 100)}"
                 if r.get("finished") else "")
              + (f", median N_T {med:.2f} {fmt_ci(r.get('nav_time_median_ci'))}"
                 if med is not None else "")
              + f", {r['wall_seconds']:.0f} s"
              + (f", {r['swimmer_steps_per_s']:,.0f} swimmer-steps/s"
                 if r.get("swimmer_steps") else ""))
    for f in summary.get("figures", []):
        print(f"  figure: {f}")


def _format_seeds(seeds: dict) -> list[str]:
    """One row per headline number: its value at each controller seed and the spread."""
    def cell(v):
        if v is None:
            return "-"
        return f"{v:.0f}" if float(v).is_integer() and abs(v) > 1 else f"{v:.3f}"

    keys = list(seeds["spread"])
    lines = [f"controller seeds {seeds['seeds']}: each headline number at each seed, "
             "min-max (std)"]
    for k in keys:
        vals = [seeds["per_seed"][str(sd)][k] for sd in seeds["seeds"]]
        sp = seeds["spread"][k]
        lines.append(f"  {k:<38} {' '.join(f'{cell(v):>7}' for v in vals)}   "
                     f"{sp['min']:.3g}-{sp['max']:.3g} ({sp['std']:.2g})")
    return lines


def _cmd_study(args, kind: str | None = None, after=None) -> int:
    from . import config, runtime
    from .studies import run_study

    cfg = config.load(args.config)
    if kind is not None and cfg.study.kind != kind:
        cfg = cfg.replace(study={"kind": kind})  # Study.reach() lays out the start grid
    cfg = _batch_override(_phases_override(cfg, args), args)
    from .cluster import pool_from_args

    runtime.init(args.arch, threads=args.threads)
    dims = [int(d) for d in args.dims.split(",")] if args.dims else None
    with _pool(pool_from_args(args)) as pool:
        summary = run_study(cfg, args.out, quick=args.quick, progress=not args.quiet,
                            arch=args.arch, dims=dims, phases=getattr(args, "phases", None),
                            limit=not getattr(args, "no_limit", False),
                            prune=not getattr(args, "no_prune", False),
                            limit_only=getattr(args, "limit_only", False), pool=pool)
    _print_study(summary)
    if after is not None:
        after(args, summary)
    return 0


def _cmd_reach(args) -> int:
    return _cmd_study(args, kind="reach", after=_record_maps if args.rerun else None)


def _record_maps(args, summary) -> None:
    """reach --rerun: a Rerun recording of each map beside its results (reach_<dim>d.rrd)."""
    from .rerun_log import record_results

    folder = Path(args.out) / summary["name"]
    for run in summary.get("runs", {}):
        path = folder / f"{run}.h5"
        if run.startswith("reach_") and path.exists():
            print(f"  recording: {record_results(path)['rrd']}")


def _batch_override(cfg, args):
    """--batch-size N: swimmers per batch, a checkpoint after each; results do not depend
    on it, so a file may be resumed with another (small on a machine that may stop)."""
    if args.batch_size is None:
        return cfg
    return cfg.replace(run={"batch_size": args.batch_size})


def _phases_override(cfg, args):
    """--phases N: release at N shedding phases instead of the config's; the results go to
    their own folder (<name>-<N>phases) so they never collide with the config's own run."""
    n = getattr(args, "phases", None)
    if n is None or n == cfg.scenarios.phases:
        return cfg
    if n < 1:
        from .config import ConfigError

        raise ConfigError(f"--phases must be at least 1, got {n}")
    return cfg.replace(name=f"{cfg.name}-{n}phases", scenarios={"phases": n})


def _cmd_reproduce(args) -> int:
    from . import runtime
    from .cluster import pool_from_args
    from .studies import reproduce

    runtime.init(args.arch, threads=args.threads)
    only = args.only.split(",") if args.only else None
    dims = [int(d) for d in args.dims.split(",")] if args.dims else None
    with _pool(pool_from_args(args)) as pool:
        for s in reproduce(args.experiments, args.out, quick=args.quick, only=only,
                           progress=not args.quiet, arch=args.arch, dims=dims,
                           batch_size=args.batch_size, pool=pool):
            _print_study(s)
    return 0


@contextlib.contextmanager
def _pool(pool):
    """A RayPool (or None) closed when the command ends, however it ends."""
    try:
        yield pool
    finally:
        if pool is not None:
            pool.close()


def _cmd_summary(args) -> int:
    from . import analysis
    from .results import read_results

    res = read_results(args.results)
    print(analysis.format_summary(res, title=str(args.results)))
    return 0


def _cmd_view(args) -> int:
    from . import runtime
    from .rerun_log import RecordingOptions, record_results

    runtime.init(args.arch)
    opt = RecordingOptions(wake=not args.no_wake, wake_every=args.wake_every,
                           mesh_every=args.mesh_every, mesh_step=args.mesh_step,
                           slice_z=args.slice_z, max_swimmers=args.max_swimmers,
                           trail_time=args.trail_time,
                           **({} if args.max_trails is None else
                              {"max_trails": args.max_trails, "map_trails": args.max_trails}))
    info = record_results(args.results, rrd=args.rrd, spawn=args.spawn, wake_path=args.wake,
                          options=opt)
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


def _cmd_wake_info(args) -> int:
    from .wakefile import read_wake

    w = read_wake(args.file, load_velocity=False)
    print(f"{args.file}: {w.dim}D wake, Re = {w.reynolds:g}")
    for lab, a in zip("xyz", w.axes):
        print(f"  {lab}: {len(a)} nodes in [{a[0]:.4g}, {a[-1]:.4g}], spacing {a[1] - a[0]:.4g} D")
    print(f"  t: {len(w.t)} snapshots in [{w.t[0]:.4g}, {w.t[-1]:.4g}], interval {w.dt:.4g} D/U")
    print(f"  velocity: {w.velocity.dtype}, shape {tuple(w.velocity.shape)}")
    print(f"  time periodic: {w.time_periodic}" + (f" (period {w.period:.5g} D/U)"
                                                    if w.time_periodic else ""))
    if w.dim == 3:
        print(f"  span periodic: {w.span_periodic}")
    solid = f"yes, {int(w.solid.sum())} solid nodes" if w.solid is not None else "no"
    print(f"  solid mask: {solid}")
    print(f"  source: {w.source}")
    import h5py

    from .wakefile import check_finite

    with h5py.File(args.file, "r") as f:  # streamed, snapshot chunk by chunk
        check_finite(str(args.file), f["velocity"], progress=True)
    print(f"  velocity finite in all {len(w.t)} snapshots")
    from .wakediag import file_diagnostics

    # reads only the snapshots it needs: fast on multi-GB 3D wakes
    diag = file_diagnostics(args.file)
    for k, v in diag.items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    return 0


def _cmd_wake_analytic(args) -> int:
    from . import analytic
    from .wakefile import write_wake

    wake = analytic.build(args.name)
    write_wake(args.out, wake)
    print(f"wrote {args.out}: {wake.source}")
    return 0


def _cmd_wake_import(args) -> int:
    from .wakeimport import ImportMapping, import_wake

    m = ImportMapping(x=args.x, y=args.y, z=args.z, t=args.t, u=args.u, v=args.v, w=args.w,
                      velocity=args.velocity, solid=args.solid, layout=args.layout or "",
                      length_scale=args.length_scale, velocity_scale=args.velocity_scale)
    if args.velocity:
        m.u = m.v = None
    p = import_wake(args.source, args.out, m, reynolds=args.re,
                    time_periodic=args.period is not None, period=args.period,
                    span_periodic=args.span_periodic, dtype=args.dtype)
    print(f"wrote {p}")
    return 0


def _cmd_wake_generate(args) -> int:
    from . import wakegen

    return wakegen.run_generate(args)


def _ray_flags(q) -> None:
    g = q.add_argument_group("a Ray cluster (pip install 'taichinav[ray]'; docs/cluster.md)")
    g.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the batches on Ray workers: --ray alone starts a cluster on this "
                   "machine, --ray auto joins the one `ray start` made, or give its address; "
                   "this process alone writes the results (the same file as without --ray)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="at most N Ray workers (default: the cluster's CPUs / --threads, or "
                   "its GPUs with --arch cuda)")
    g.add_argument("--ship-wake", action="store_true",
                   help="send the wake to the workers through Ray's object store (nodes "
                   "without a shared filesystem) instead of each reading it from its path")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichinav", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"taichinav {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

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
    _ray_flags(r)
    r.set_defaults(func=_cmd_run)

    def study_flags(q):
        q.add_argument("--out", default="results", metavar="FOLDER",
                       help="results folder: each study writes FOLDER/<name>/ (its results "
                       "files, figures and summary.json; default results/)")
        q.add_argument("--quick", action="store_true",
                       help="fewer scenarios and a coarser sweep (minutes on a CPU); written "
                       "to <name>-quick/, apart from the full run")
        q.add_argument("--dims", default=None, metavar="LIST",
                       help="wake dimensions to run, overriding study.dims: 2, 3 or 2,3")
        q.add_argument("--arch", default="auto", choices=["auto", "cpu", "cuda", "vulkan"],
                       help=ARCH_HELP)
        q.add_argument("--threads", type=int, default=None, metavar="N",
                       help="CPU threads (default: all cores, or 1 per Ray worker; results "
                       "do not depend on it)")
        q.add_argument("--batch-size", type=int, default=None, metavar="N",
                       help="override run.batch_size: swimmers per batch, the results file is "
                       "written after each (results do not depend on it)")
        q.add_argument("--quiet", action="store_true", help="no progress bars")
        _ray_flags(q)

    st = sub.add_parser("study", help="run one study config (experiments/*.toml) + figures")
    st.add_argument("config", help="study config, a TOML file with a [study] section "
                    "(experiments/*.toml)")
    study_flags(st)
    st.set_defaults(func=_cmd_study)
    rc = sub.add_parser("reach", help="reachability maps of a config (N_T over a grid)")
    rc.add_argument("config", help="reachability config, a TOML file whose scenarios are "
                    "a reach_grid (experiments/reach_start.toml, reach_target.toml)")
    rc.add_argument("--phases", type=int, default=None, metavar="N",
                    help="release at N shedding phases instead of the config's; the results "
                    "go to their own folder, <name>-<N>phases/")
    rc.add_argument("--no-limit", action="store_true",
                    help="skip the time-optimal limit (the HJ solve of the earliest arrival "
                    "at every node) that is otherwise computed beside the MPC map")
    rc.add_argument("--limit-only", action="store_true",
                    help="compute only the time-optimal limit's maps (seconds to minutes), "
                    "no MPC swimmer (limit_only_phase<k>.png)")
    rc.add_argument("--no-prune", action="store_true",
                    help="roll out every node, also those the limit certifies unreachable "
                    "(T* beyond max_time plus the solver's error margin; status 5 otherwise)")
    rc.add_argument("--rerun", action="store_true",
                    help="also write a Rerun recording of each map beside its results "
                    "(reach_<dim>d.rrd: N_T per phase, the limit's classes, some paths)")
    study_flags(rc)
    rc.set_defaults(func=_cmd_reach)
    rp = sub.add_parser("reproduce", help="every study of experiments/: the paper's figures "
                        "and ours, into results/")
    rp.add_argument("--experiments", default="experiments", metavar="FOLDER",
                    help="folder of study configs (default experiments/)")
    rp.add_argument("--only", default=None, metavar="NAMES",
                    help="run only these studies: comma-separated config names, e.g. "
                    "horizon,bounds (default: every config of the folder)")
    study_flags(rp)
    rp.set_defaults(func=_cmd_reproduce)

    s = sub.add_parser("summary", help="success fraction and N_T statistics of a results file")
    s.add_argument("results", help="a results file (HDF5) written by run, study or reach")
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

    w = sub.add_parser("wake", help="wake files: info, generate, import, analytic")
    wsub = w.add_subparsers(dest="wake_command", required=True)
    wi = wsub.add_parser("info", help="describe and validate a wake file")
    wi.add_argument("file", help="a wake file (HDF5, the format of docs/file-formats.md)")
    wi.set_defaults(func=_cmd_wake_info)
    wa = wsub.add_parser("analytic", help="write an analytic wake file")
    wa.add_argument("name", choices=["uniform", "rotation", "double_gyre", "abc", "karman",
                                     "karman3d"],
                    help="uniform stream, solid-body rotation, double gyre (time periodic), "
                    "ABC flow (3D), kinematic Karman street behind a cylinder (2D), or that "
                    "street extruded along a periodic span with a spanwise mode (3D)")
    wa.add_argument("--out", required=True, metavar="FILE", help="wake file to write")
    wa.set_defaults(func=_cmd_wake_analytic)
    wm = wsub.add_parser("import", help="turn a user's DNS (HDF5 or .npz) into a wake file")
    wm.add_argument("source", help="the user's DNS: an HDF5 file or a NumPy .npz")
    wm.add_argument("--out", required=True, metavar="FILE", help="wake file to write")
    wm.add_argument("--re", type=float, required=True,
                    help="Reynolds number U D / nu of the source flow")
    for name in ("x", "y", "t"):
        wm.add_argument(f"--{name}", default=name, help=f"array holding {name} (default {name})")
    wm.add_argument("--z", default=None, help="array holding z (3D)")
    wm.add_argument("--u", default="u", help="array holding u (default u)")
    wm.add_argument("--v", default="v", help="array holding v (default v)")
    wm.add_argument("--w", default=None, help="array holding w (3D)")
    wm.add_argument("--velocity", default=None, metavar="NAME",
                    help="one array (..., dim) holding the velocity, instead of u, v, w")
    wm.add_argument("--solid", default=None, help="array holding the solid mask")
    wm.add_argument("--layout", default=None,
                    help="axis order of the velocity arrays, e.g. txy, tzyx (default txy in "
                    "2D, txyz in 3D)")
    wm.add_argument("--period", type=float, default=None, metavar="T",
                    help="mark the wake time periodic with period T, in the source's time "
                    "unit (scaled like t)")
    wm.add_argument("--span-periodic", action="store_true",
                    help="mark a 3D wake periodic in z (the span)")
    wm.add_argument("--length-scale", type=float, default=1.0, metavar="D",
                    help="the source's length unit in cylinder diameters (default 1)")
    wm.add_argument("--velocity-scale", type=float, default=1.0, metavar="U",
                    help="the source's speed unit in free-stream speeds (default 1)")
    wm.add_argument("--dtype", default="float32", choices=["float32", "float16"],
                    help="stored velocity precision (default float32; float16 halves the "
                    "file)")
    wm.set_defaults(func=_cmd_wake_import)
    try:
        from . import wakegen
    except ImportError:
        wakegen = None
    if wakegen is not None:
        wg = wsub.add_parser("generate", help="make a cylinder wake with the LBM solver")
        wakegen.add_generate_arguments(wg)
        wg.set_defaults(func=_cmd_wake_generate)
    return p


def main(argv: list[str] | None = None) -> int:
    from .config import ConfigError
    from .navigate import RunError
    from .results import ResultsFormatError
    from .runtime import BackendError
    from .wakefile import WakeFormatError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, WakeFormatError, ResultsFormatError, RunError, BackendError,
            ValueError, OSError, zipfile.BadZipFile) as e:  # OSError: unwritable, disk full
        print(f"taichinav: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("taichinav: interrupted; finished batches are kept (use --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
