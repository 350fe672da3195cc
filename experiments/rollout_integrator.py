"""Does a cheaper rollout integrator change outcomes? (justifies the MPPI default)

Runs the default wake crossing (60 pairs x 5 phases, 2D LBM wake) with MPPI rollouts by RK4
at two seeds (the sampling-noise floor) and by RK2 and Euler at the first seed; the plant is
RK4 throughout. Prints and writes results/rollout_integrator/summary.json: per variant the
success fraction, median N_T, and against RK4 seed 0 the number of scenarios whose success
differs and the median |delta N_T| over scenarios reached by both.

    python experiments/rollout_integrator.py
"""

import json
from pathlib import Path

import numpy as np

from taichinav import config
from taichinav.navigation.results import read_results
from taichinav.navigation.run_loop import run_experiment
from taichinav.wake.resolve import wake_file

OUT = Path("results/rollout_integrator")
VARIANTS = [("rk4_seed0", "rk4", 0), ("rk4_seed1", "rk4", 1), ("euler_seed0", "euler", 0),
            ("rk2_seed0", "rk2", 0)]


def main():
    base = config.load(Path(__file__).parent / "default.toml")
    OUT.mkdir(parents=True, exist_ok=True)
    res = {}
    for name, integ, seed in VARIANTS:
        cfg = base.replace(controller={"rollout_integrator": integ}, run={"seed": seed})
        cfg = cfg.replace(name=f"rollout_{name}")
        path = OUT / f"{name}.h5"
        run_experiment(cfg, path, resume=True, progress=True, wake=wake_file(cfg.wake))
        res[name] = read_results(path)
    ref = res["rk4_seed0"]
    rows = []
    for name, r in res.items():
        ok = r.status == 1
        both = ok & (ref.status == 1)
        rows.append(dict(variant=name, success=float(ok.mean()),
                         nav_time_median=float(np.median(r.nav_time[ok])),
                         success_differs_from_rk4_seed0=int(np.sum(ok != (ref.status == 1))),
                         median_abs_dnt=float(np.median(np.abs(r.nav_time[both]
                                                               - ref.nav_time[both]))),
                         wall_seconds=float(r.attrs.get("wall_seconds", np.nan))))
        print(json.dumps(rows[-1]))
    (OUT / "summary.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
