"""Wake generation: a cylinder wake from the lattice-Boltzmann solver, written as a wake file.

This module holds the default wake's cache and the command line; the rest lives in
``wakeconfig`` (the settings and the lattice numbers derived from them), ``wakelattice`` (the
solver of a configuration and its measured rate) and ``wakerun`` (the checkpointed run loop
and recording). Every name is importable from here.

Typical use::

    path = ensure_default_wake(dim=2, re=300.0)   # generates once (~minutes), then cached

    python -m taichinav.wake.generate --dim 3 --re 300 --resume     # or: taichinav wake generate
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from ..paths import data_dir
from .lattice import estimate, format_estimate
from .lbm_config import CS, GenerateConfig, cost, default_config
from .lbm_run import CHECKPOINT_VERSION, InstabilityError, generate, running_strouhal
from .lbm_work import checkpoint_path, work_dir

__all__ = [
    "CHECKPOINT_VERSION", "CS", "GenerateConfig", "InstabilityError", "add_generate_arguments",
    "checkpoint_path", "config_from_args", "cost", "default_config", "default_wake_path",
    "ensure_default_wake", "estimate", "format_estimate", "generate", "main", "output_path",
    "run_generate", "running_strouhal", "work_dir",
]


# ------------------------------------------------------------------- cache paths
def default_wake_path(dim: int, re: float) -> Path:
    """Cache path of the default wake, e.g. data/wakes/cylinder2d_re300.h5."""
    return data_dir() / "wakes" / f"cylinder{int(dim)}d_re{float(re):g}.h5"


def output_path(cfg: GenerateConfig) -> Path:
    """Where `wake generate` writes without --out: the default wake's cache path for the
    default settings, that path with _n<cells/D> for another resolution; any other change
    must be named with --out, so that a one-off run never replaces the default wake."""
    base = default_config(cfg.dim, cfg.reynolds)
    path = default_wake_path(cfg.dim, cfg.reynolds)
    if cfg == base:
        return path
    if cfg == dataclasses.replace(base, resolution=cfg.resolution):
        return path.with_name(f"{path.stem}_n{cfg.resolution}{path.suffix}")
    changed = [f.name for f in dataclasses.fields(cfg)
               if getattr(cfg, f.name) != getattr(base, f.name) and f.name != "resolution"]
    raise ValueError(f"settings other than the default wake's ({', '.join(changed)}) need "
                     "--out FILE, so that the default wake's cache is not replaced")


def ensure_default_wake(dim: int = 2, re: float = 300.0, progress: bool = True) -> Path:
    """Return the default wake's path, generating it first if it is not cached."""
    path = default_wake_path(dim, re)
    if path.exists():
        _warn_if_stale(path, default_config(dim, re))
        return path
    from ..backend import runtime

    if runtime.current_arch() is None:
        runtime.init()
    generate(default_config(dim, re), path, resume=True, progress=progress)
    return path


def _warn_if_stale(path: Path, cfg: GenerateConfig) -> None:
    """A cached default wake made by older default settings is still used (remaking a 3D
    wake takes an hour or more), but never silently: results record its hash either way."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            made = f.attrs.get("generate_config")
    except OSError:
        return
    if made is None:
        return
    made = GenerateConfig.from_json(made.decode() if isinstance(made, bytes) else made)
    if made != cfg:
        changed = [f.name for f in dataclasses.fields(cfg)
                   if getattr(made, f.name) != getattr(cfg, f.name)]
        print(f"taichinav: warning: the cached default wake {path} was made with older default "
              f"settings ({', '.join(changed)} differ); using it. Delete it, or run `taichinav "
              f"wake generate --dim {cfg.dim} --re {cfg.reynolds:g}` after moving it, to make "
              "the current default", file=sys.stderr)


# ------------------------------------------------------------------------- CLI
def add_generate_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``taichinav wake generate``."""
    p = parser
    p.add_argument("--dim", type=int, choices=(2, 3), required=True,
                   help="2 (a plane) or 3 (a periodic span)")
    p.add_argument("--re", type=float, default=300.0, help="Reynolds number (default 300)")
    p.add_argument("--resolution", type=int, default=None, metavar="CELLS_PER_D",
                   help="lattice cells per diameter (default 20 in 2D, 12 in 3D)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="output wake file (default: the cache, "
                   "data/wakes/cylinder<dim>d_re<re>.h5)")
    p.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint in <out>.work/ if there is one")
    p.add_argument("--arch", default="auto", choices=("auto", "cpu", "cuda", "vulkan"),
                   help="where the solver runs: auto takes CUDA, then a Vulkan GPU, then the "
                   "CPU, never a software Vulkan driver such as lavapipe (default auto)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    p.add_argument("--mach", type=float, default=None,
                   help="largest lattice Mach number, which sets the lattice time step "
                   "(default 0.15)")
    p.add_argument("--spinup", type=float, default=None, help="simulated time before recording "
                   "starts, D/U (default 40 in 2D, 50 in 3D, 110 in 3D from 20 cells/D: "
                   "a finer wake turns three-dimensional later)")
    p.add_argument("--record", type=float, default=None, help="recorded window, D/U (60)")
    p.add_argument("--out-interval", type=float, default=None, help="time between "
                   "snapshots, D/U (default 0.05)")
    p.add_argument("--out-spacing", type=float, default=None,
                   help="output grid spacing, D (0.05 in 2D, 0.1 in 3D)")
    p.add_argument("--region", type=float, nargs=4, default=None,
                   metavar=("X0", "X1", "Y0", "Y1"),
                   help="region written to the file, D (default -2 12 -4 4; in 3D "
                   "over the whole span)")
    p.add_argument("--domain", type=float, nargs=3, default=None,
                   metavar=("XMIN", "XMAX", "YHALF"),
                   help="lattice extent, D: x in [XMIN, XMAX], y in [-YHALF, YHALF] (default "
                   "-10 20 12 in 2D, -10 17 10 in 3D)")
    p.add_argument("--span", type=float, default=None, help="3D spanwise period, D (4)")
    p.add_argument("--collision", default=None, choices=("rr", "bgk"),
                   help="collision model: rr, recursive regularized (default; stable with "
                   "tau close to 0.5, so at coarse resolution), or bgk, single relaxation time")
    p.add_argument("--streaming", default=None, choices=("pull", "aa"),
                   help="LBM streaming: pull, two population buffers (the 2D default), or aa, "
                   "one buffer streamed in place (the 3D default: half the memory, twice the "
                   "rate on a CPU; docs/wake.md)")
    p.add_argument("--storage", default=None, choices=("f32", "f16s"),
                   help="population storage with --streaming aa: f32 (default) or f16s, "
                   "float16 of f - w (half the memory again, but it moves St by 0.9%% and "
                   "Cl rms by 2.1%% on the 3D wake: docs/wake.md)")
    p.add_argument("--dtype", default=None, choices=("float32", "float16"),
                   help="stored velocity precision (default float32 in 2D, float16 in 3D, "
                   "which halves the file)")
    p.add_argument("--seed", type=int, default=None, help="seed of the 3D perturbation")
    p.add_argument("--initial-state", type=Path, default=None, metavar="CHECKPOINT",
                   help="start from the state in another run's checkpoint of the same flow "
                   "(`--keep-work` keeps a run's last one) instead of a uniform stream: its "
                   "developed wake recorded again, on another --region, --out-spacing or "
                   "--record, after a short --spinup")
    p.add_argument("--keep-work", action="store_true",
                   help="keep <out>.work/ (the last checkpoint and the record) after success")
    p.add_argument("--checkpoint-every", type=float, default=180.0,
                   help="seconds between checkpoints (180)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--estimate", action="store_true",
                   help="print what the run would cost (lattice, memory, file size, and the "
                   "wall time from a few steps timed here), write nothing and exit")


def config_from_args(args) -> GenerateConfig:
    over = {"resolution": args.resolution, "mach": args.mach, "spinup": args.spinup,
                "record": args.record, "out_interval": args.out_interval,
                "out_spacing": args.out_spacing, "span": args.span, "collision": args.collision,
                "dtype": args.dtype, "seed": args.seed,
                "streaming": getattr(args, "streaming", None),
                "storage": getattr(args, "storage", None)}
    if args.region is not None:
        over["region"] = tuple(args.region)
    if args.domain is not None:
        over["x_min"], over["x_max"], over["y_half"] = args.domain
    cfg = default_config(args.dim, args.re, **over)
    cfg.validate()
    return cfg


def check_output(out: Path, resume: bool) -> bool:
    """Whether `out` is already complete (a resume has nothing to do); refuses to start over
    on a finished wake or an unfinished run's checkpoint: hours of a 3D run (or a wake that
    results files name by hash) are not thrown away by a repeated command."""
    if resume and out.exists() and not work_dir(out).exists():
        return True
    if not resume:
        if checkpoint_path(out).exists():
            raise ValueError(f"{work_dir(out)} holds an unfinished run of {out}; pass --resume "
                             "to continue it or delete that folder to start over")
        if out.exists():
            raise ValueError(f"{out} already exists; delete it to generate it again, or "
                             "choose --out")
    return False


def run_generate(args) -> int:
    """Entry point of ``taichinav wake generate``; returns the exit code."""
    from ..backend import runtime

    cfg = config_from_args(args)
    state = getattr(args, "initial_state", None)
    if state is not None and not Path(state).is_file():
        raise ValueError(f"--initial-state {state}: no such checkpoint")
    if state is not None and args.out is None:
        raise ValueError("a run from --initial-state needs --out FILE (it is not the default "
                         "wake)")
    out = Path(args.out) if args.out is not None else output_path(cfg)
    if args.resume and out.exists() and not work_dir(out).exists():
        print(f"{out} is already complete; nothing to resume")
        return 0
    if not args.estimate:
        check_output(out, args.resume)
    arch = runtime.init(arch=args.arch, threads=args.threads)
    if args.estimate:
        est = estimate(cfg)
        print(format_estimate(cfg, est))
        print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                          for k, v in est.items()}))
        return 0
    print(f"generating {out}: {cfg.dim}D Re={cfg.reynolds:g}, {cfg.resolution} cells/D, "
          f"lattice {'x'.join(map(str, cfg.shape))} = {cfg.cells / 1e6:.2f} M cells, tau "
          f"{cfg.tau:.4f}, u_lattice {cfg.u_lattice:.4f}, {cfg.steps_per_output} steps per "
          f"snapshot, {cfg.n_record} snapshots, arch {arch}", file=sys.stderr)
    try:
        stats = generate(cfg, out, resume=args.resume, progress=not args.no_progress,
                         checkpoint_every=args.checkpoint_every,
                         keep_work=getattr(args, "keep_work", False),
                         initial_state=getattr(args, "initial_state", None))
    except InstabilityError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({k: (round(v, 5) if isinstance(v, float) else v)
                      for k, v in stats.items()}))
    from .diagnostics import unsettled

    warn = unsettled(stats)
    if warn:
        print(f"taichinav: warning: {out}: {warn}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m taichinav.wake.generate",
                                     description="Generate a cylinder wake file (LBM).")
    add_generate_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_generate(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
