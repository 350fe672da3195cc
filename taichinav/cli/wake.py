"""The wake commands: info, analytic, import and generate (the last only where the LBM
solver imports)."""

from __future__ import annotations

from pathlib import Path


def _cmd_wake_info(args) -> int:
    from ..api import Wake
    from ..wake.wall import wall_source

    w = Wake.open(args.file, load_velocity=False)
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
    print(f"  body's wall: {wall_source(w)}")
    print(f"  source: {w.source}")
    import h5py

    from ..wake.file import check_finite

    with h5py.File(args.file, "r") as f:  # streamed, snapshot chunk by chunk
        check_finite(str(args.file), f["velocity"], progress=True)
    print(f"  velocity finite in all {len(w.t)} snapshots")
    # reads only the snapshots it needs: fast on multi-GB 3D wakes
    diag = w.fidelity()
    for k, v in diag.items():
        print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}")
    from ..wake.diagnostics import unsettled

    warn = unsettled(diag)
    if warn:
        print(f"  warning: {warn}")
    return 0


def _cmd_wake_convergence(args) -> int:
    import json

    from ..wake.convergence import markdown, resolution_table

    table = resolution_table(args.files)
    print(markdown(table))
    if args.json:
        from ..paths import atomic_output

        with atomic_output(args.json) as tmp:
            Path(tmp).write_text(json.dumps(table, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


def _cmd_wake_analytic(args) -> int:
    from ..api import Wake

    wake = Wake.analytic(args.name)
    wake.save(args.out)
    print(f"wrote {args.out}: {wake.source}")
    return 0


def _cmd_wake_import(args) -> int:
    from ..wake.dns_import import ImportMapping, import_wake
    from ..wake.netcdf import import_netcdf, is_netcdf

    if is_netcdf(args.source):  # named dimensions: axes and components found by xarray
        if args.layout:
            raise ValueError("--layout orders the axes of bare arrays; a NetCDF file names "
                             "its dimensions (name the axes with --x, --y, --z, --t)")
        p = import_netcdf(args.source, args.out, reynolds=args.re, x=args.x, y=args.y,
                          z=args.z, t=args.t, u=args.u, v=args.v, w=args.w,
                          velocity=args.velocity, solid=args.solid,
                          wall_distance=args.wall_distance, length_scale=args.length_scale,
                          velocity_scale=args.velocity_scale,
                          time_periodic=args.period is not None, period=args.period,
                          span_periodic=args.span_periodic, dtype=args.dtype)
        print(f"wrote {p}")
        return 0
    m = ImportMapping(x=args.x or "x", y=args.y or "y", z=args.z, t=args.t or "t",
                      u=args.u or "u", v=args.v or "v", w=args.w,
                      velocity=args.velocity, solid=args.solid,
                      wall_distance=args.wall_distance, layout=args.layout or "",
                      length_scale=args.length_scale, velocity_scale=args.velocity_scale)
    if args.velocity:
        m.u = m.v = None
    p = import_wake(args.source, args.out, m, reynolds=args.re,
                    time_periodic=args.period is not None, period=args.period,
                    span_periodic=args.span_periodic, dtype=args.dtype)
    print(f"wrote {p}")
    return 0


def _cmd_wake_generate(args) -> int:
    from ..wake import generate as wakegen

    return wakegen.run_generate(args)


def add_wake_parser(sub) -> None:
    """The wake command and its subcommands."""
    w = sub.add_parser("wake", help="wake files: info, generate, import, analytic")
    wsub = w.add_subparsers(dest="wake_command", required=True)
    wi = wsub.add_parser("info", help="describe and validate a wake file")
    wi.add_argument("file", help="a wake file (HDF5, the format of docs/file-formats.md)")
    wi.set_defaults(func=_cmd_wake_info)
    wc = wsub.add_parser("convergence", help="how a generated wake's statistics converge "
                         "with resolution: the values at each, the observed order and a "
                         "Richardson estimate (docs/wake.md)")
    wc.add_argument("files", nargs="+", metavar="FILE",
                    help="wakes of one flow made by `wake generate` at two or more "
                    "resolutions (three for an order)")
    wc.add_argument("--json", type=Path, default=None, metavar="FILE",
                    help="also write the table as JSON")
    wc.set_defaults(func=_cmd_wake_convergence)
    wa = wsub.add_parser("analytic", help="write an analytic wake file")
    wa.add_argument("name", choices=["uniform", "rotation", "double_gyre", "abc", "karman",
                                     "karman3d"],
                    help="uniform stream, solid-body rotation, double gyre (time periodic), "
                    "ABC flow (3D), kinematic Karman street behind a cylinder (2D), or that "
                    "street extruded along a periodic span with a spanwise mode (3D)")
    wa.add_argument("--out", required=True, metavar="FILE", help="wake file to write")
    wa.set_defaults(func=_cmd_wake_analytic)
    wm = wsub.add_parser("import", help="turn a user's DNS (HDF5, .npz or NetCDF) into a wake "
                         "file")
    wm.add_argument("source", help="the user's DNS: an HDF5 file, a NumPy .npz, or NetCDF "
                    "(.nc, NetCDF-3 or -4: read with xarray, the axes and velocity components "
                    "found by name or CF attributes unless named)")
    wm.add_argument("--out", required=True, metavar="FILE", help="wake file to write")
    wm.add_argument("--re", type=float, required=True,
                    help="Reynolds number U D / nu of the source flow")
    for name in ("x", "y", "t"):
        wm.add_argument(f"--{name}", default=None, help=f"array holding {name} (default {name})")
    wm.add_argument("--z", default=None, help="array holding z (3D)")
    wm.add_argument("--u", default=None, help="array holding u (default u)")
    wm.add_argument("--v", default=None, help="array holding v (default v)")
    wm.add_argument("--w", default=None, help="array holding w (3D)")
    wm.add_argument("--velocity", default=None, metavar="NAME",
                    help="one array (..., dim) holding the velocity, instead of u, v, w")
    wm.add_argument("--solid", default=None, help="array holding the solid mask")
    wm.add_argument("--wall-distance", default=None, metavar="NAME",
                    help="array holding the signed distance to the body's surface (positive "
                    "in the fluid, the source's length unit): the wall below the grid step, "
                    "shared by the swimmers and the time-optimal limit; without it the wall "
                    "is the solid mask's staircase")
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
        from ..wake import generate as wakegen
    except ImportError:
        wakegen = None
    if wakegen is not None:
        wg = wsub.add_parser("generate", help="make a cylinder wake with the LBM solver")
        wakegen.add_generate_arguments(wg)
        wg.set_defaults(func=_cmd_wake_generate)
