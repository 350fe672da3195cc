"""The study commands: study (one config of experiments/), reach (its reachability maps)
and reproduce (every study), and how a study's summary is printed."""

from __future__ import annotations

from pathlib import Path

from .options import ARCH_HELP, ray_flags


def _cmd_study(args, kind: str | None = None, after=None) -> int:
    from .. import api

    dims = [int(d) for d in args.dims.split(",")] if args.dims else None
    summary = api.study(args.config, args.out, quick=args.quick, dims=dims,
                        phases=getattr(args, "phases", None), batch_size=args.batch_size,
                        limit=not getattr(args, "no_limit", False),
                        prune=not getattr(args, "no_prune", False),
                        limit_only=getattr(args, "limit_only", False), kind=kind,
                        progress=not args.quiet, arch=args.arch, threads=args.threads,
                        ray=args.ray, workers=args.workers, ship_wake=args.ship_wake,
                        ray_timeout=getattr(args, "ray_timeout", None))
    _print_study(summary)
    if after is not None:
        after(args, summary)
    return 0


def _cmd_reach(args) -> int:
    return _cmd_study(args, kind="reach", after=_record_maps if args.rerun else None)


def _record_maps(args, summary) -> None:
    """reach --rerun: a Rerun recording of each map beside its results (reach_<dim>d.rrd)."""
    from ..api import record

    folder = Path(args.out) / summary["name"]
    for run in summary.get("runs", {}):
        path = folder / f"{run}.h5"
        if run.startswith("reach_") and path.exists():
            print(f"  recording: {record(path, arch=args.arch)['rrd']}")


def _cmd_reproduce(args) -> int:
    from .. import api

    only = args.only.split(",") if args.only else None
    dims = [int(d) for d in args.dims.split(",")] if args.dims else None
    for s in api.reproduce(args.experiments, args.out, quick=args.quick, only=only, dims=dims,
                           batch_size=args.batch_size, progress=not args.quiet,
                           arch=args.arch, threads=args.threads, ray=args.ray,
                           workers=args.workers, ship_wake=args.ship_wake,
                           ray_timeout=getattr(args, "ray_timeout", None)):
        _print_study(s)
    return 0


def _print_study(summary: dict) -> None:
    import json

    from ..analysis.stats import fmt_ci, format_compare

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
        from ..analysis.robustness import markdown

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


def _study_flags(q) -> None:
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
    ray_flags(q)


def add_study_parsers(sub) -> None:
    """The study, reach and reproduce commands."""
    st = sub.add_parser("study", help="run one study config (experiments/*.toml) + figures")
    st.add_argument("config", help="study config, a TOML file with a [study] section "
                    "(experiments/*.toml)")
    _study_flags(st)
    st.set_defaults(func=_cmd_study)
    rc = sub.add_parser(
        "reach", help="reachability maps of a config (N_T over a grid)",
        epilog="The config's [limit] section sets how the limit is solved and what it costs: "
        "forward (auto, the default, and front: a 2D map from a start by tracking the "
        "reached set's boundary, converged at refine 3 in about 10 s here, 15 s with its "
        "error check; level_set: the grid solve, which 3D maps and maps to a target always "
        "use), refine (0, the default: 3 for the front, 2 for a 2D level set, about 4x the "
        "solve on the wake's own nodes; 1 in 3D, where 2 costs 16x), error_check (true: the "
        "same solve at half the resolution gives each T* its measured error, about +25% in "
        "2D), tolerance (0.25 D/U: a T* with a larger error is reported as not converged), "
        "certify (true: a certificate per reached row is flown through the swimmers' plant, "
        "from a start the optimal path, to a target the time-optimal feedback; T* is never "
        "later than a flight), wall_check (true: on a field that slips on the wall, [wake] "
        "no_slip = false, a 2D front is solved again with the body's wall a quarter grid "
        "step out and in, and each T*'s error covers what that moves, about twice its "
        "solve; a no-slip field, the default, needs none), reinit_every (0: "
        "never reinitialise the level set). docs/reachability.md gives the "
        "measurements.")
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
                    "(T* beyond max_time by more than its measured error; status 5 otherwise)")
    rc.add_argument("--rerun", action="store_true",
                    help="also write a Rerun recording of each map beside its results "
                    "(reach_<dim>d.rrd: N_T per phase, the limit's classes, some paths)")
    _study_flags(rc)
    rc.set_defaults(func=_cmd_reach)
    rp = sub.add_parser("reproduce", help="every study of experiments/: the paper's figures "
                        "and ours, into results/")
    rp.add_argument("--experiments", default="experiments", metavar="FOLDER",
                    help="folder of study configs (default experiments/)")
    rp.add_argument("--only", default=None, metavar="NAMES",
                    help="run only these studies: comma-separated config names, e.g. "
                    "horizon,bounds (default: every config of the folder)")
    _study_flags(rp)
    rp.set_defaults(func=_cmd_reproduce)
