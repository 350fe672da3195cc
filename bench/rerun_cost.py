"""Rerun logging cost: recording size and time of `taichinav view`, and `run --rerun` slowdown.

Prints one JSON object per case and writes them all to bench/results/rerun.json.

    python bench/rerun_cost.py --results RESULTS.h5            # view: logging seconds, file size
    python bench/rerun_cost.py --config CONFIG.toml --live     # run with and without --rerun

The live case alternates runs without and with the logger (``--repeats`` pairs) and reports
the median wall times, the slowdown, and the time spent inside the logger.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _cpu() -> float:
    """CPU seconds used by this process so far, all threads (Taichi's and Rerun's)."""
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def view_case(results: str, rrd: str | None, opts) -> dict:
    from taichinav.rerun import record_results

    with tempfile.TemporaryDirectory() as d:
        out = rrd or str(Path(d) / "view.rrd")
        info = record_results(results, out, options=opts)
    return {"what": "rerun view", "results": results, "swimmers": info["swimmers"],
            "wake_frames": info["wake_frames"], "seconds": round(info["seconds"], 3),
            "megabytes": round(info["bytes"] / 1e6, 2)}


def live_case(config_path: str, repeats: int, arch: str) -> dict:
    from taichinav import config
    from taichinav.navigation.run_loop import run_experiment
    from taichinav.rerun import LiveLogger
    from taichinav.wake.resolve import wake_file

    cfg = config.load(config_path)
    plain, live, inside, after, sizes, cpu_plain, cpu_live = [], [], [], [], [], [], []
    with tempfile.TemporaryDirectory() as d:
        for r in range(repeats):
            for with_logger in (False, True):
                out = Path(d) / f"res_{r}_{int(with_logger)}.h5"
                rrd = Path(d) / f"live_{r}.rrd"
                logger = LiveLogger(cfg, target=str(rrd)) if with_logger else None
                t0 = time.perf_counter()
                c0 = _cpu()
                run_experiment(cfg, out, progress=False, arch=arch, logger=logger,
                               wake=wake_file(cfg.wake))
                if logger is not None:
                    logger.close()
                    live.append(time.perf_counter() - t0)
                    cpu_live.append(_cpu() - c0)
                    inside.append(logger.seconds)
                    after.append(logger.seconds_after)
                    sizes.append(rrd.stat().st_size)
                else:
                    plain.append(time.perf_counter() - t0)
                    cpu_plain.append(_cpu() - c0)
    base, with_log = statistics.median(plain), statistics.median(live)
    return {"what": "run --rerun", "config": config_path, "arch": arch, "repeats": repeats,
            "median_seconds_plain": round(base, 3), "median_seconds_rerun": round(with_log, 3),
            "slowdown": round(with_log / base - 1, 4),
            "median_cpu_seconds_plain": round(statistics.median(cpu_plain), 3),
            "median_cpu_seconds_rerun": round(statistics.median(cpu_live), 3),
            "cpu_slowdown": round(statistics.median(cpu_live) / statistics.median(cpu_plain) - 1,
                                  4),
            "median_seconds_in_logger": round(statistics.median(inside), 3),
            "median_seconds_in_logger_after_run": round(statistics.median(after), 3),
            "logger_share": round(statistics.median(inside) / base, 4),
            "megabytes": round(statistics.median(sizes) / 1e6, 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", help="results file for the view case")
    ap.add_argument("--rrd", help="keep the view recording here")
    ap.add_argument("--config", help="experiment TOML for the live case")
    ap.add_argument("--live", action="store_true", help="run the live case")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--arch", default="auto")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "rerun.json"))
    args = ap.parse_args(argv)

    from taichinav.backend import runtime
    from taichinav.rerun import RecordingOptions

    arch = runtime.init(args.arch, threads=args.threads)
    rows = []
    if args.results:
        rows.append(view_case(args.results, args.rrd, RecordingOptions()))
        print(json.dumps(rows[-1]), flush=True)
    if args.live and args.config:
        rows.append(live_case(args.config, args.repeats, arch))
        print(json.dumps(rows[-1]), flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
