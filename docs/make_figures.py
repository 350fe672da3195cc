"""Make every figure of README.md and docs/ from the code: `python docs/make_figures.py`.

Each figure is drawn from a results file or a wake file that a taichinav command writes here;
no number in a figure is typed in. The commands are the documented ones, run in this process
through `taichinav.cli.main.main`, so each docs page can quote the command behind its figure:

    taichinav run --out results/docs/default.h5                       (full: the main job)
    taichinav study experiments/controllers.toml --quick              (quick)
    taichinav study experiments/horizon.toml --quick --dims 2         (quick)
    taichinav study experiments/bounds.toml --quick --dims 2          (quick)
    taichinav study experiments/forecast.toml --quick --dims 2        (quick)
    taichinav study experiments/case_long.toml --dims 2               (full: one swimmer)
    taichinav reach experiments/reach_target.toml --quick --dims 2    (quick)
    taichinav reach experiments/reach_start.toml --quick --dims 2     (quick)

and with --limit (the wake crossing with the time-optimal time to go: one backward HJ solve per
target, about 40 min in 2D and 2 h in 3D on a 2-core CPU; full settings):

    taichinav run experiments/crossing_time_to_go.toml --resume       (and _3d, crossing_3d)
    taichinav summary default.h5 --limit-from crossing_time_to_go.h5 --plot crossing_limit_2d.png

and with --crawl (the crawl along the wall on the default and a 40 cells/D 2D wake; the LBM
takes 15 min the first time):

    taichinav wake generate --dim 2 --resolution 40 --out-spacing 0.025 \\
        --out data/wakes/cylinder2d_re300_n40.h5 --resume
    python experiments/crawl_resolution.py             (and --no-slip)

"quick" is the studies' --quick: 12 start/target pairs x 2 shedding phases instead of 60 x 5,
5 horizons instead of 10, a 2 x 2 bound grid instead of 3 x 5, a 40 x 20 reach grid at one
phase instead of 200 x 100 at three. The full settings take hours on a CPU (docs/studies.md
gives them and what they found); the quick ones give the same kind of figure in minutes.

Only the 2D wake is used by default: the default 3D wake takes 1.5 to 2 hours of LBM on a
2-core CPU the first time. `--dims 2,3` adds the 3D halves (and the 2D-against-3D figures of
the crossing study), generating the 3D wake first if it is not cached.

Results go to results/docs/ (ignored by git; finished files are reused, delete the folder to
recompute); the figures to docs/figures/, each under 300 KB. Not run in CI. From scratch, with
the 2D wake cached, it takes about 4 minutes on a 2-core CPU (251 s on a 2-core AMD EPYC at
nice 19 with another job on the second core); the wake adds about 4 minutes the first time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIGURES = ROOT / "docs" / "figures"
LIMIT = 300_000  # bytes per PNG


def shrink(src: Path, dst: Path, limit: int = LIMIT) -> Path:
    """Copy a PNG to dst, as a 256-colour palette image and smaller if it is over `limit`."""
    from PIL import Image

    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    if dst.stat().st_size <= limit:
        return dst
    img = Image.open(src).convert("RGB")
    scale = 1.0
    while True:
        w, h = int(img.width * scale), int(img.height * scale)
        small = img.resize((w, h), Image.LANCZOS) if scale < 1 else img
        small.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)
        if dst.stat().st_size <= limit or scale < 0.3:
            return dst
        scale *= 0.85


def cli(*argv: str) -> None:
    """Run one taichinav command in this process (Taichi is initialised once)."""
    from taichinav.cli.main import main

    print("\n$ taichinav " + " ".join(argv), flush=True)
    t0 = time.perf_counter()
    rc = main(list(argv))
    if rc:
        raise SystemExit(f"taichinav {' '.join(argv)} failed with exit code {rc}")
    print(f"  ({time.perf_counter() - t0:.0f} s)", flush=True)


def wake_and_swimmers(results: Path, dst: Path) -> Path:
    """The picture of README.md: omega_z of the default 2D wake at the release of shedding
    phase 0, and that phase's swimmers of the main job (reached: coloured, others: grey)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from taichinav.navigation.results import read_results
    from taichinav.plots import figures as plots

    res = read_results(results)
    rows = np.flatnonzero(res.group == 0)
    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    im, _ = plots.draw_vorticity(ax, res.attrs["wake_path"], float(res.release_time[rows[0]]),
                                 absolute=False)
    fig.colorbar(im, ax=ax, shrink=0.8, label="omega_z at release (U/D)")
    for j in rows:
        tr = res.trajectory[j]
        ok = np.isfinite(tr[:, 0])
        reached = res.status[j] == 1
        ax.plot(tr[ok, 0], tr[ok, 1], lw=0.9 if reached else 0.6,
                color="tab:orange" if reached else "0.35", alpha=0.9 if reached else 0.5)
    ax.plot(res.start[rows, 0], res.start[rows, 1], "k.", ms=3)
    ax.plot(res.target[rows, 0], res.target[rows, 1], "o", mfc="none", mec="k", ms=4)
    n_ok = int((res.status[rows] == 1).sum())
    ax.set_title(f"main job, shedding phase 0: {len(rows)} swimmers (dots) cross the 2D wake "
                 f"to their targets (circles); {n_ok} reach (orange)", fontsize=9)
    ax.set_xlim(-2, 12)
    ax.set_ylim(-4, 4)
    path = dst.with_suffix(".tmp.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    shrink(path, dst)
    path.unlink()
    return dst


def wake_forces(wake: Path, dst: Path) -> Path:
    """Drag and lift coefficients of the LBM run that made a wake, from its diagnostics,
    with the recorded window shaded and the measured St and mean Cd in the title."""
    import h5py
    import matplotlib.pyplot as plt

    with h5py.File(wake, "r") as f:
        t = f["diagnostics/time"][:]
        cd = f["diagnostics/cd"][:]
        cl = f["diagnostics/cl"][:]
        t0, t1 = float(f["t"][0]), float(f["t"][-1])
        a = dict(f.attrs)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 3.8), sharex=True, layout="constrained")
    for ax, y, lab in ((a1, cd, "C_d"), (a2, cl, "C_l")):
        ax.plot(t, y, lw=0.8)
        ax.axvspan(t0, t1, color="tab:green", alpha=0.1)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    a1.set_ylim(min(0.8, float(cd[t > 5].min())), float(cd[t > 5].max()) * 1.05)
    a2.set_xlabel("t (D/U); shaded: the recorded window written to the wake file")
    a1.set_title(f"{int(a['dim'])}D cylinder, Re = {float(a['reynolds']):g}, "
                 f"{int(a['resolution'])} cells/D: St = {float(a['measured_st']):.4f}, mean "
                 f"Cd = {float(a['measured_cd_mean']):.3f}, Cl rms = "
                 f"{float(a['measured_cl_rms']):.3f} (over the window)", fontsize=9)
    path = dst.with_suffix(".tmp.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    shrink(path, dst)
    path.unlink()
    return dst


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dims", default="2",
                   help="wakes to use: 2 (default, minutes) or 2,3 (needs the default 3D wake, "
                   "1.5-2 h of LBM on a 2-core CPU if it is not cached)")
    p.add_argument("--out", default="results/docs", metavar="FOLDER",
                   help="where the commands write their results (default results/docs)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="CPU threads (default: all cores)")
    p.add_argument("--limit", action="store_true",
                   help="also the wake crossing with the time to go and N_T against the limit "
                   "(crossing_limit_<dim>d.png; 40 min in 2D, 2 h more in 3D on 2 cores)")
    p.add_argument("--crawl", action="store_true",
                   help="also the crawl along the wall on the default and a 40 cells/D 2D wake "
                   "(crawl_resolution.png, crawl_resolution_no_slip.png; 15 min of LBM if "
                   "that wake is not cached, then 5 min)")
    args = p.parse_args(argv)
    dims = sorted({int(d) for d in args.dims.split(",")})
    os.chdir(ROOT)  # the commands name experiments/ and results/ relative to the checkout
    t_start = time.perf_counter()
    out = Path(args.out)
    from taichinav.backend import runtime

    runtime.init("auto", threads=args.threads)
    d = ",".join(str(x) for x in dims)
    FIGURES.mkdir(parents=True, exist_ok=True)
    made: list[Path] = []

    def take(src: Path, name: str) -> None:
        made.append(shrink(Path(src), FIGURES / name))

    # the main job, full size (generates the default 2D wake on first use: minutes)
    main_res = out / "default.h5"
    cli("run", "--out", str(main_res), "--quiet")
    from taichinav.navigation.results import read_results
    from taichinav.navigation.run_loop import load_wake_cached
    from taichinav.navigation.scenarios import shedding_period
    from taichinav.plots import figures as plots

    res = read_results(main_res)
    wake2d = Path(res.attrs["wake_path"])
    made.append(wake_and_swimmers(main_res, FIGURES / "wake_swimmers.png"))
    made.append(wake_forces(wake2d, FIGURES / "wake2d_forces.png"))
    tmp = out / "main_nav_time.png"
    plots.nav_time_distribution({2: res}, tmp,
                                period={2: shedding_period(load_wake_cached(wake2d)[0])})
    take(tmp, "main_nav_time.png")

    q = ["--quick", "--out", str(out), "--quiet"]
    cli("study", "experiments/controllers.toml", *q)
    take(out / "controllers-quick" / "controllers.png", "controllers_quick.png")
    cli("study", "experiments/horizon.toml", "--dims", d, *q)
    take(out / "horizon-quick" / "horizon.png", "horizon_quick.png")
    cli("study", "experiments/bounds.toml", "--dims", d, *q)
    for k in dims:
        take(out / "bounds-quick" / f"bounds_{k}d.png", f"bounds_quick_{k}d.png")
    cli("study", "experiments/forecast.toml", "--dims", d, *q)
    take(out / "forecast-quick" / "forecast.png", "forecast_quick.png")
    take(out / "forecast-quick" / "forecast_horizon.png", "forecast_horizon_quick.png")
    # one swimmer: full settings
    cli("study", "experiments/case_long.toml", "--dims", d, "--out", str(out), "--quiet")
    take(out / "case_long" / "fig3_case.png", "case_long.png")
    if 3 in dims:
        cli("study", "experiments/crossing.toml", *q)
        take(out / "crossing-quick" / "fig1b_nav_time.png", "crossing_quick.png")
        take(out / "crossing-quick" / "fig2_classes.png", "classes_quick.png")
        cli("study", "experiments/spanwise_bound.toml", "--out", str(out), "--quiet")
        take(out / "spanwise_bound" / "appendix_eta3.png", "spanwise_bound.png")
    cli("reach", "experiments/reach_target.toml", "--dims", d, *q)
    take(out / "reach_target-quick" / "reach_phase0.png", "reach_target_quick.png")
    cli("reach", "experiments/reach_start.toml", "--dims", d, *q)
    take(out / "reach_start-quick" / "reach_phase0.png", "reach_start_quick.png")
    # the limit's measured error and its flown certificates on the full 2D map (the front,
    # the default: 1 min)
    cli("reach", "experiments/reach_start.toml", "--limit-only", "--dims", "2", "--phases", "1",
        "--out", str(out), "--quiet")
    take(out / "reach_start-1phases" / "limit_certificates_phase0.png",
         "limit_certificates_2d.png")
    # the map to the case target (3 phases), its measured error and the flown feedback
    cli("reach", "experiments/reach_target.toml", "--limit-only", "--dims", d, "--out",
        str(out), "--quiet")
    take(out / "reach_target" / "limit_certificates_phase0.png",
         "limit_certificates_to_target.png")
    # the same map from the start by the level set ([limit] forward = "level_set", 3 min)
    cli("reach", "experiments/reach_start_level_set.toml", "--limit-only", "--dims", "2",
        "--phases", "1", "--out", str(out), "--quiet")
    take(out / "reach_start_level_set-1phases" / "limit_certificates_phase0.png",
         "limit_certificates_2d_level_set.png")
    if args.crawl:
        # the crawl along the wall on two 2D wakes (experiments/crawl_resolution.py)
        fine = Path("data/wakes/cylinder2d_re300_n40.h5")
        if not fine.exists():
            cli("wake", "generate", "--dim", "2", "--resolution", "40", "--out-spacing",
                "0.025", "--out", str(fine), "--resume")
        for extra, tag in (([], ""), (["--no-slip"], "_no_slip")):
            subprocess.run([sys.executable, "experiments/crawl_resolution.py", *extra],
                           check=True)
            take(Path(f"results/crawl_resolution{tag}/crawl_resolution.png"),
                 f"crawl_resolution{tag}.png")
    if args.limit:
        # the main job's scenarios against the limit a time-to-go run solved on them
        crossings = {2: ("experiments/crossing_time_to_go.toml", None)}
        if 3 in dims:
            crossings[3] = ("experiments/crossing_time_to_go_3d.toml",
                            "experiments/crossing_3d.toml")
        for k, (ttg_cfg, paper_cfg) in crossings.items():
            ttg = out / Path(ttg_cfg).with_suffix(".h5").name
            cli("run", ttg_cfg, "--out", str(ttg), "--resume", "--quiet")
            paper = main_res
            if paper_cfg is not None:
                paper = out / Path(paper_cfg).with_suffix(".h5").name
                cli("run", paper_cfg, "--out", str(paper), "--resume", "--quiet")
            cli("summary", str(paper), "--limit-from", str(ttg), "--plot",
                str(out / f"crossing_limit_{k}d.png"))
            take(out / f"crossing_limit_{k}d.png", f"crossing_limit_{k}d.png")

    print(f"\n{len(made)} figures in {FIGURES.relative_to(ROOT)}/, "
          f"{time.perf_counter() - t_start:.0f} s in all:")
    for f in made:
        size = f.stat().st_size
        print(f"  {f.name}: {size / 1e3:.0f} KB" + ("  OVER 300 KB" if size > LIMIT else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
