"""The paper's studies and ours: thin orchestration over run_experiment + plots.

Each study is an experiment config with a [study] section (experiments/*.toml). Its runs go to
results/<name>/<variant>.h5 (resumable: an interrupted study continues where it stopped), its
figures to results/<name>/*.png and its numbers to results/<name>/summary.json.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..config import ExperimentConfig, load
from ..navigation.results import read_results
from ..navigation.run_loop import RunError, run_experiment
from ..navigation.scenarios import shedding_period
from ..plots import figures as plots
from ..provenance import code_version
from ..wake.resolve import wake_file
from . import metrics as analysis

QUICK = {
    "scenarios": {"count": 12, "phases": 2},
    "horizons": (1, 2, 5, 10, 20),
    "eta_x": (0.85, 0.95),
    "eta_y": (0.1, 0.3),
    "grid_shape": (40, 20),  # (also taichinav.analysis.reach.QUICK_GRID)
}


class Study:
    def __init__(self, cfg: ExperimentConfig, out_root: Path, quick=False, progress=True,
                 arch=None, dims=None, phases=None, limit=True, prune=True,
                 limit_only=False, pool=None):
        self.cfg = cfg
        self.pool = pool  # a taichinav.navigation.cluster.RayPool: batches run on its workers
        self.limit_only = limit_only  # reach: the limit's maps alone, no MPC swimmer
        self.limit = limit  # the time-optimal limit beside reachability maps (--no-limit)
        self.prune = prune and limit  # skip rows it certifies unreachable (--no-prune)
        self.quick = quick
        self.phases = phases  # asked for explicitly (--phases): wins over --quick's count
        self.name = cfg.name + ("-quick" if quick else "")
        self.out = Path(out_root) / self.name
        self.progress = progress
        self.arch = arch
        self.dims = tuple(dims or cfg.study.dims)
        self.summary: dict = {"study": cfg.study.kind, "name": self.name, "quick": quick}
        self.figures: list[Path] = []
        self._periods: dict[int, float] = {}
        if quick:
            self.cfg = cfg.replace(scenarios=QUICK["scenarios"])
        if phases is not None:
            self.cfg = self.cfg.replace(scenarios={"phases": int(phases)})
        w = self.cfg.wake
        if w.source == "file" and "{dim}" not in w.path and len(set(self.dims)) > 1:
            # one file is one wake: its "2D" and "3D" runs would compare it with itself
            raise RunError(f"wake.path = {w.path!r} names one wake file but the study runs "
                           f"{' and '.join(f'{d}D' for d in self.dims)}: put {{dim}} in the "
                           "path (one file per dimension) or pass --dims")
        from ..backend import device

        device.check_config(self.cfg)  # gradient MPC, float16 on Vulkan: before any run

    # ---- helpers ----------------------------------------------------------------------
    def config(self, dim: int, **changes) -> ExperimentConfig:
        c = self.cfg.replace(wake={"dim": dim})
        return c.replace(**changes) if changes else c

    def run(self, variant: str, cfg: ExperimentConfig, prune=None):
        path = self.out / f"{variant}.h5"
        t0 = time.perf_counter()
        run_experiment(cfg, path, resume=True, progress=self.progress, arch=self.arch,
                       prune=prune, pool=self.pool,
                       wake=wake_file(cfg.wake, progress=self.progress))
        res = read_results(path)
        self.summary.setdefault("runs", {})[variant] = {
            **analysis.group_stats(res), "swimmers": res.n,
            "wall_seconds": float(res.attrs.get("wall_seconds", time.perf_counter() - t0)),
            "swimmer_steps": int(res.attrs.get("swimmer_steps", 0)),
            "taichinav_version": res.attrs.get("taichinav_version"),
            **({"resumed_with": res.attrs["resumed_with"]} if "resumed_with" in res.attrs
               else {}),
            **({"pruned": int(res.attrs["pruned"])} if res.attrs.get("pruned") else {})}
        run = self.summary["runs"][variant]
        run["swimmer_steps_per_s"] = run["swimmer_steps"] / max(run["wall_seconds"], 1e-9)
        # the study's own wake of each dimension (the first run's: a robustness study's finer
        # wakes are named in its own summary)
        self.summary.setdefault("wakes", {}).setdefault(f"{cfg.wake.dim}D", {
            "path": res.attrs.get("wake_path"), "sha256": res.attrs.get("wake_sha256")})
        return res

    def wake_path(self, dim: int) -> Path:
        return wake_file(self.config(dim).wake, progress=self.progress)

    def period(self, dim: int) -> float:
        """The shedding period T_p of the study's wake of this dimension (D/U)."""
        if dim not in self._periods:
            from ..navigation.run_loop import load_wake_cached

            self._periods[dim] = shedding_period(load_wake_cached(self.wake_path(dim))[0])
        return self._periods[dim]

    def horizon_sweep(self, dim: int, horizons, name: str, done=None, **controller):
        """Success and median N_T at each horizon (steps) in one wake, the runs named
        name.format(h=H); `done` maps horizons to results already run. Returns (T_H / T_p,
        success, median N_T, {"success_ci": [...], "median_nt_ci": [...]}: their 95%
        intervals, [low, high] or None, at each horizon)."""
        succ, med, ci = [], [], {"success_ci": [], "median_nt_ci": []}
        for h in horizons:
            r = (done or {}).get(h)
            if r is None:
                r = self.run(name.format(h=h), self.config(dim, controller={
                    **controller, "horizon": h}))
            st = analysis.group_stats(r)
            succ.append(st["success"])
            med.append(st.get("nav_time_median", np.nan))
            ci["success_ci"].append(st.get("success_ci"))
            ci["median_nt_ci"].append(st.get("nav_time_median_ci"))
        return np.asarray(horizons) * self.cfg.swimmer.dt / self.period(dim), succ, med, ci

    def finish(self) -> dict:
        self.summary["code_version"] = code_version()
        self.summary["figures"] = [str(p) for p in self.figures]
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "summary.json").write_text(json.dumps(self.summary, indent=1,
                                                          default=float))
        return self.summary

    # ---- the studies ------------------------------------------------------------------
    def crossing(self):
        """Fig. 1b and Fig. 2: the wake crossing in 2D and 3D."""
        res = {d: self.run(f"crossing_{d}d", self.config(d)) for d in self.dims}
        periods = {d: self.period(d) for d in self.dims}
        self.summary["periods"] = periods
        self.figures.append(plots.nav_time_distribution(
            res, self.out / "fig1b_nav_time.png", period=periods,
            intervals={d: analysis.group_stats(r) for d, r in res.items()}))
        if set(self.dims) == {2, 3}:
            self.summary["compare_2d_3d"] = analysis.compare_2d_3d(res[2], res[3],
                                                                  period=periods[3])
            self.figures.append(plots.class_trajectories(
                res[2], res[3], self.wake_path(2), self.wake_path(3),
                self.out / "fig2_classes.png"))
        if self.cfg.study.seeds:
            self.summary["seeds"] = self._seed_spread(res)
            from ..plots.uncertainty import seed_spread

            c = self.summary.get("compare_2d_3d", {})
            self.figures.append(seed_spread(self.summary["seeds"], self.out / "seeds.png",
                                            base_ci={k: c.get(f"{k}_ci") for k in c}))

    def _seed_spread(self, base: dict) -> dict:
        """The crossing at each of study.seeds: every headline number per seed, its spread
        (min, max, std) over the seeds: the controller's own noise, to set beside the
        2D-against-3D difference and its interval."""
        seeds = sorted(set(self.cfg.study.seeds) | {int(self.cfg.run.seed)})
        per: dict = {}
        for seed in seeds:
            res = {d: base[d] if seed == self.cfg.run.seed else self.run(
                f"crossing_{d}d_seed{seed}", self.config(d, run={"seed": seed}))
                for d in self.dims}
            row = {}
            for d in self.dims:
                st = analysis.group_stats(res[d], ci=False)
                row[f"reached_{d}d"] = st["reached"]
                row[f"success_{d}d"] = st["success"]
                row[f"nav_time_median_{d}d"] = st.get("nav_time_median")
            if set(self.dims) == {2, 3}:
                c = analysis.compare_2d_3d(res[2], res[3], period=self.period(3))
                row.update({k: c[k] for k in ("success_3d_minus_2d", "delta_nt_median",
                                              "faster_2d_fraction",
                                              "nav_time_median_reached_3d_minus_2d")})
                row["fails_2d_only"] = c["classes"]["2D fails"]
                row["fails_3d_only"] = c["classes"]["3D fails"]
                row["faster_2d"] = c["classes"]["2D faster"]
                row["faster_3d"] = c["classes"]["3D faster"]
            per[seed] = row
        spread = {}
        for k in per[seeds[0]]:
            v = np.array([np.nan if per[s][k] is None else per[s][k] for s in seeds], float)
            spread[k] = {"min": float(np.nanmin(v)), "max": float(np.nanmax(v)),
                         "mean": float(np.nanmean(v)), "std": float(np.nanstd(v, ddof=1))
                         if len(v) > 1 else 0.0}
        return {"seeds": seeds, "per_seed": {str(s): per[s] for s in seeds}, "spread": spread}

    def _case_cfg(self, dim, **controller):
        s = self.cfg.study
        c = self.config(dim, scenarios={"kind": "list", "starts": [list(s.case_start)],
                                        "targets": [list(s.case_target)], "phases": 1})
        return c.replace(controller=controller) if controller else c

    def case(self):
        """Fig. 3: the case study x0 = (4.34, -2.65, 1), target (3.36, 0.29, 1)."""
        runs = {}
        for d in self.dims:
            runs[d] = (self.run(f"case_{d}d", self._case_cfg(d)), self.wake_path(d))
        self.figures.append(plots.case_study(runs, self.out / "fig3_case.png",
                                             snapshots=self.cfg.study.snapshots))
        if set(self.dims) == {2, 3}:
            nt = {d: float(runs[d][0].nav_time[0]) for d in (2, 3)}
            self.summary["nav_time"] = nt
            if all(np.isfinite(v) for v in nt.values()):
                self.summary["delta_nt"] = nt[2] - nt[3]
                self.summary["delta_nt_over_period"] = self.summary["delta_nt"] / self.period(3)

    def spanwise_bound(self):
        """Appendix: eta_3 = 0.2 against 0.5 on the case study (3D)."""
        runs = {}
        b = self.cfg.controller.bounds
        for ez in self.cfg.study.eta_z:
            runs[f"eta_3 = {ez:g}"] = self.run(
                f"spanwise_eta3_{ez:g}", self._case_cfg(3, bounds=(b[0], b[1], ez)))
        self.figures.append(plots.spanwise_bound(runs, self.out / "appendix_eta3.png"))

    def horizon(self):
        """Success and median N_T against T_H / T_p; the paper: success once T_H >= 0.1 T_p."""
        hs = list(QUICK["horizons"] if self.quick else self.cfg.study.horizons)
        series, table = {}, {}
        for d in self.dims:
            x, succ, med, ci = self.horizon_sweep(d, hs, f"horizon_{d}d_H{{h}}")
            series[f"{d}D"] = (x, succ, med, ci)  # each wake's own shedding period
            table[f"{d}D"] = {"T_H/T_p": x.tolist(), "success": succ, "median_nt": med, **ci}
        self.summary["horizon"] = table
        xs = np.asarray(hs) * self.cfg.swimmer.dt / self.period(self.dims[0])
        self.figures.append(plots.sweep(xs, series, self.out / "horizon.png",
                                        "T_H / T_p", claim=0.1, claim_label="paper: 0.1 T_p"))

    def bounds(self):
        """Actuation-bound sweep eta_2 x eta_1 (eta_3 fixed)."""
        ex = list(QUICK["eta_x"] if self.quick else self.cfg.study.eta_x)
        ey = list(QUICK["eta_y"] if self.quick else self.cfg.study.eta_y)
        b3 = self.cfg.controller.bounds[2]
        for d in self.dims:
            succ = np.zeros((len(ex), len(ey)))
            med = np.zeros_like(succ)
            ci = {"success_ci": [[None] * len(ey) for _ in ex],
                  "median_nt_ci": [[None] * len(ey) for _ in ex]}
            for i, a in enumerate(ex):
                for j, b in enumerate(ey):
                    r = self.run(f"bounds_{d}d_{a:g}_{b:g}",
                                 self.config(d, controller={"bounds": (a, b, b3)}))
                    st = analysis.group_stats(r)
                    succ[i, j] = st["success"]
                    med[i, j] = st.get("nav_time_median", np.nan)
                    ci["success_ci"][i][j] = st.get("success_ci")
                    ci["median_nt_ci"][i][j] = st.get("nav_time_median_ci")
            self.summary[f"bounds_{d}d"] = {"eta_x": ex, "eta_y": ey, "success": succ.tolist(),
                                            "median_nt": med.tolist(), **ci}
            self.figures.append(plots.bounds_map(ex, ey, succ, med,
                                                 self.out / f"bounds_{d}d.png",
                                                 title=f"{d}D wake crossing",
                                                 success_ci=ci["success_ci"],
                                                 median_ci=ci["median_nt_ci"]))

    def controllers(self):
        """MPPI against gradient MPC on the same scenarios, in each wake of study.dims (2D by
        default); with both wakes, the 2D-against-3D comparison with each controller."""
        per_dim = {}
        for d in self.dims:
            res = {k: self.run(f"controller_{k}_{d}d", self.config(d, controller={"kind": k}))
                   for k in self.cfg.study.controllers}
            per_dim[d] = res
            ka, kb = self.cfg.study.controllers[:2]
            a, b = res[ka], res[kb]
            both = (a.status == 1) & (b.status == 1)
            # the second controller is the reference: median_nav_time_ratio = N_T(a) / N_T(b)
            # over the scenarios both reach (the "within 5%" figure)
            summary = {
                "reached": {k: int((r.status == 1).sum()) for k, r in res.items()},
                "median_nt": {k: float(np.median(r.nav_time[r.status == 1])) for k, r in
                              res.items() if (r.status == 1).any()},
                "median_nt_both": {k: float(np.median(r.nav_time[both]))
                                   for k, r in res.items()} if both.any() else {},
                "median_energy_both": {k: float(np.median(r.energy[both]))
                                       for k, r in res.items()} if both.any() else {},
                "reference": kb, "compared": ka,
                "comparison": analysis.compare_to_reference(b, a)}
            key = "controllers" if len(self.dims) == 1 else f"controllers_{d}d"
            self.summary[key] = summary
            name = "controllers.png" if len(self.dims) == 1 else f"controllers_{d}d.png"
            self.figures.append(plots.controller_comparison(
                a, b, self.out / name, names=tuple(self.cfg.study.controllers[:2])))
        if set(self.dims) == {2, 3}:
            self.summary["compare_2d_3d"] = {
                k: analysis.compare_2d_3d(per_dim[2][k], per_dim[3][k], period=self.period(3))
                for k in self.cfg.study.controllers}

    def forecast(self):
        """What the planner's knowledge of the flow is worth: the wake crossing with the exact
        forecast (the paper's assumption), the current flow frozen over the horizon, and a
        still-water model, on the same scenarios, in each wake."""
        models = list(self.cfg.study.forecasts)
        runs = {d: {m: self.run(f"forecast_{m}_{d}d", self.config(d, controller={
            "forecast": m})) for m in models} for d in self.dims}
        ref = "exact" if "exact" in models else models[0]
        self.summary["forecast"] = {
            d: {m: analysis.compare_to_reference(by[ref], by[m]) for m in models if m != ref}
            for d, by in runs.items()}
        self.figures.append(plots.forecast_comparison(
            runs, self.out / "forecast.png", reference=ref,
            success_ci={d: {m: analysis.group_stats(r)["success_ci"] for m, r in by.items()}
                        for d, by in runs.items()}))
        # a forecast matters more the further the planner looks ahead: repeat at more horizons
        base = int(self.cfg.controller.horizon)
        hs = sorted({base, *(int(h) for h in self.cfg.study.forecast_horizons)})
        if len(hs) == 1:
            return
        series, table = {}, {}
        for d in self.dims:
            for m in models:
                x, succ, med, ci = self.horizon_sweep(d, hs, f"forecast_{m}_{d}d_H{{h}}",
                                                      done={base: runs[d][m]}, forecast=m)
                series[f"{m}, {d}D"] = (x, succ, med, ci)
                table.setdefault(f"{d}D", {"T_H/T_p": x.tolist()})[m] = {
                    "success": succ, "median_nt": med, **ci}
        self.summary["forecast_by_horizon"] = table
        self.figures.append(plots.sweep(None, series, self.out / "forecast_horizon.png",
                                        "T_H / T_p"))

    def robustness(self):
        """Each 2D-against-3D conclusion against each check (taichinav.analysis.robustness)."""
        from .robustness import robustness_study

        if set(self.dims) != {2, 3}:
            raise RunError("the robustness study compares 2D with 3D: it needs --dims 2,3")
        robustness_study(self)

    def reach(self):
        """Reachability maps with the time-optimal limit beside them (taichinav.analysis.reach)."""
        from .reach import reach_study

        reach_study(self)


def run_study(cfg: ExperimentConfig, out_root="results", quick=False, progress=True,
              arch=None, dims=None, phases=None, limit=True, prune=True,
              limit_only=False, pool=None) -> dict:
    """Run one study config; return its summary (also written to summary.json)."""
    st = Study(cfg, Path(out_root), quick=quick, progress=progress, arch=arch, dims=dims,
               phases=phases, limit=limit, prune=prune, limit_only=limit_only, pool=pool)
    getattr(st, cfg.study.kind)()
    return st.finish()


def study_configs(folder="experiments") -> list[Path]:
    """The study configs of a folder (TOML files with a [study] section), in name order."""
    import tomllib

    out = []
    for p in sorted(Path(folder).glob("*.toml")):
        if "study" in tomllib.loads(p.read_text()):
            out.append(p)
    return out


def reproduce(folder="experiments", out_root="results", quick=False, only=None,
              progress=True, arch=None, dims=None, batch_size=None, pool=None) -> list[dict]:
    """Every study of `folder` (or those named in `only`, by name or file stem)."""
    if not Path(folder).is_dir():
        raise ValueError(f"{folder} is not a folder of study configs")
    configs = [(p, load(p)) for p in study_configs(folder)]
    if not configs:
        raise ValueError(f"{folder}/ holds no study config (a TOML file with a [study] "
                         "section)")
    if only:
        known = {p.stem for p, _ in configs} | {c.name for _, c in configs}
        unknown = sorted(set(only) - known)
        if unknown:
            raise ValueError(f"no study named {', '.join(unknown)} in {folder}/ (there are: "
                             f"{', '.join(sorted(p.stem for p, _ in configs))})")
        configs = [(p, c) for p, c in configs if c.name in only or p.stem in only]
    if batch_size is not None:
        configs = [(p, c.replace(run={"batch_size": batch_size})) for p, c in configs]
    return [run_study(c, out_root, quick=quick, progress=progress, arch=arch, dims=dims,
                      pool=pool) for _, c in configs]
