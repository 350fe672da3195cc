"""Experiment configuration: frozen dataclasses read from TOML, with one-sentence errors.

Sections: [wake], [swimmer], [controller], [scenarios], [run], [study], [limit]. Every key
has a default taken from the paper (Q = I, R = diag(0.1, 10, 0.1), eta = (0.9, 0.2, 0.5),
H = 10, dt = 0.05, success radius D/3). Unknown sections or keys are refused, so a typo never
falls through.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


class ConfigError(ValueError):
    """An experiment config is malformed (one sentence naming the key and the problem)."""


@dataclass(frozen=True)
class WakeConfig:
    """Where the wake comes from.

    source: "default" (the cached default LBM wake of `dim`, generated on first use),
    "analytic" (an analytic wake named by `analytic`, written to a wake file first), or
    "file" (the wake file at `path`).
    """

    source: str = "default"
    dim: int = 2
    reynolds: float = 300.0
    path: str = ""
    analytic: str = "karman"
    dtype: str = "auto"  # device storage: auto (field.device_dtype), float32, float16
    # ghost velocities inside the wall so that the field vanishes on it, as the flow does
    # (Wake.no_slip); false: the field as stored, 0 inside the body, which slips on the wall
    # by up to half the nearest fluid node's velocity (docs/reachability.md)
    no_slip: bool = True

    def validate(self):
        _choice("wake.source", self.source, ("default", "analytic", "file"))
        _choice("wake.dim", self.dim, (2, 3))
        _choice("wake.dtype", self.dtype, ("auto", "float32", "float16"))
        if self.source == "file" and not self.path:
            raise ConfigError("wake.path must name a wake file when wake.source = 'file'")


@dataclass(frozen=True)
class SwimmerConfig:
    dt: float = 0.05
    integrator: str = "rk4"
    max_time: float = 40.0  # D/U; a swimmer still active then has timed out
    success_radius: float = 1.0 / 3.0  # D
    save_every: int = 10  # trajectory decimation, in plant steps

    def validate(self):
        _positive("swimmer.dt", self.dt)
        _positive("swimmer.max_time", self.max_time)
        _positive("swimmer.success_radius", self.success_radius)
        _choice("swimmer.integrator", self.integrator, ("euler", "rk2", "rk4"))
        if int(self.save_every) < 1:
            raise ConfigError("swimmer.save_every must be a positive integer")

    @property
    def max_steps(self) -> int:
        return int(round(self.max_time / self.dt))


@dataclass(frozen=True)
class ControllerConfig:
    """MPC settings. Q, R, bounds are per axis (x, y, z); 2D uses the first two."""

    kind: str = "mppi"  # mppi | gradient | time_optimal (feedback on the limit) | none
    horizon: int = 10  # steps of dt: T_H = horizon * dt
    samples: int = 256  # MPPI K
    # MPPI defaults tuned against gradient MPC on the 2D wake crossing (docs/controllers.md)
    temperature: float = 0.1  # relative to each swimmer's cost spread (mean - min)
    noise_scale: float = 0.5  # sampling std as a fraction of the bound, per axis
    noise_correlation: float = 0.8  # share of the noise held over the horizon (0 = white)
    q: tuple = (1.0, 1.0, 1.0)
    r: tuple = (0.1, 10.0, 0.1)
    bounds: tuple = (0.9, 0.2, 0.5)
    # the plant is RK4; Euler rollouts change about as many wake-crossing outcomes as a change
    # of seed does (3 vs 2 of 300, experiments/rollout_integrator.py) at a third of the cost
    rollout_integrator: str = "euler"
    penalty: float = 1000.0  # cost per remaining horizon step of a rollout that leaves/hits
    iterations: int = 30  # gradient MPC: projected-gradient iterations per control step
    # what the planner knows of the flow over its horizon: "exact" (the wake as it will be,
    # the paper's assumption), "frozen" (the flow of the current instant held over the
    # horizon: it senses the flow but cannot forecast it), "still" (no flow: it plans its own
    # motion only, knowing where the body and the field's edges are)
    forecast: str = "exact"
    # "time_to_go": MPPI and gradient MPC add terminal_weight x the time-optimal time to go
    # (D/U, from the backward HJ solve to each target) at the end of every rollout / plan: a
    # cost-to-go that knows the way home beyond the horizon
    terminal: str = "none"
    terminal_weight: float = 10.0

    def validate(self):
        _choice("controller.kind", self.kind, ("mppi", "gradient", "time_optimal", "none"))
        _choice("controller.terminal", self.terminal, ("none", "time_to_go"))
        if float(self.terminal_weight) < 0:
            raise ConfigError("controller.terminal_weight must be non-negative")
        if self.terminal != "none" and self.kind not in ("mppi", "gradient"):
            raise ConfigError(f"controller.terminal = {self.terminal!r} is an MPC option "
                              f"(mppi or gradient), not one of controller.kind = "
                              f"{self.kind!r}")
        _choice("controller.forecast", self.forecast, ("exact", "frozen", "still"))
        if int(self.iterations) < 1:
            raise ConfigError("controller.iterations must be at least 1")
        _choice("controller.rollout_integrator", self.rollout_integrator,
                ("euler", "rk2", "rk4"))
        if int(self.horizon) < 1:
            raise ConfigError("controller.horizon must be at least 1 step")
        if int(self.samples) < 2:
            raise ConfigError("controller.samples must be at least 2")
        _positive("controller.temperature", self.temperature)
        _positive("controller.noise_scale", self.noise_scale)
        if not 0.0 <= float(self.noise_correlation) < 1.0:
            raise ConfigError("controller.noise_correlation must be in [0, 1)")
        for name in ("q", "r", "bounds"):
            v = getattr(self, name)
            if len(v) != 3:
                raise ConfigError(f"controller.{name} needs 3 values (x, y, z), got {len(v)}")
            if any(float(a) < 0 for a in v):
                raise ConfigError(f"controller.{name} must be non-negative, got {list(v)}")
        if any(float(a) <= 0 for a in self.bounds):
            raise ConfigError(f"controller.bounds must be positive, got {list(self.bounds)}")


@dataclass(frozen=True)
class ScenarioConfig:
    """Start/target pairs.

    kind "wake_crossing": `count` pairs, start y in start_y, target y in target_y, both x in
    x_range, start and target on one z plane drawn from z_range (3D); each pair released at
    `phases` shedding phases spread over one period (group = phase index).
    kind "list": explicit `starts` and `targets` (lists of points), released at each phase.
    """

    kind: str = "wake_crossing"  # wake_crossing | list | reach_grid
    count: int = 60
    phases: int = 5
    seed: int = 1
    # the paper: starts y < 0 and targets y > 0 either side of the wake, x "in the wake"; its
    # navigation subdomain is |y| <= 2 and its case study starts at y = -2.65
    x_range: tuple = (1.0, 8.0)
    start_y: tuple = (-2.7, -0.3)
    target_y: tuple = (0.3, 2.0)
    z_range: tuple = (0.0, 2.0)
    release_offset: float = 0.0  # D/U after shedding phase 0 (scenarios.phase_origin)
    starts: tuple = ()
    targets: tuple = ()
    # reach_grid: every start on a grid_shape grid over grid_x x grid_y heading for `anchor`
    # (mode "to_target"), or every target on the grid from the start `anchor` ("from_start")
    grid_shape: tuple = (200, 100)
    grid_x: tuple = (-1.0, 10.0)
    grid_y: tuple = (-3.0, 3.0)
    anchor: tuple = (3.36, 0.29, 1.0)
    mode: str = "to_target"

    def validate(self):
        _choice("scenarios.kind", self.kind, ("wake_crossing", "list", "reach_grid"))
        _choice("scenarios.mode", self.mode, ("to_target", "from_start"))
        if len(self.grid_shape) != 2 or min(int(a) for a in self.grid_shape) < 1:
            raise ConfigError("scenarios.grid_shape must be [nx, ny] with positive counts")
        if len(self.anchor) not in (2, 3):
            raise ConfigError("scenarios.anchor must be a 2- or 3-component point")
        if int(self.phases) < 1:
            raise ConfigError("scenarios.phases must be at least 1")
        if self.kind == "wake_crossing" and int(self.count) < 1:
            raise ConfigError("scenarios.count must be at least 1")
        for name in ("x_range", "start_y", "target_y", "z_range", "grid_x", "grid_y"):
            v = getattr(self, name)
            if len(v) != 2 or float(v[0]) > float(v[1]):
                raise ConfigError(f"scenarios.{name} must be [low, high], got {list(v)}")
        if self.kind == "list":
            if not self.starts or len(self.starts) != len(self.targets):
                raise ConfigError("scenarios.starts and scenarios.targets must be non-empty "
                                  "lists of the same length")


@dataclass(frozen=True)
class StudyConfig:
    """What a study sweeps (experiments/*.toml); the other sections give its base run.

    kind: crossing (2D against 3D: N_T distributions, delta-N_T classes), case (one
    start/target pair in both wakes), horizon (T_H sweep), bounds (eta_1 x eta_2 sweep),
    spanwise_bound (eta_3 on the case study), controllers (MPPI against gradient MPC),
    reach (reachability maps), forecast (what the planner's knowledge of the flow is worth:
    exact, frozen and still-water models on the wake crossing), robustness (each 2D-against-
    3D conclusion against its interval, the controller's seeds and finer wakes).
    """

    kind: str = "crossing"
    dims: tuple = (2, 3)
    horizons: tuple = (1, 2, 3, 5, 7, 10, 15, 20, 30, 40)
    eta_x: tuple = (0.85, 0.9, 0.95)
    eta_y: tuple = (0.1, 0.15, 0.2, 0.25, 0.3)
    eta_z: tuple = (0.2, 0.5)
    case_start: tuple = (4.34, -2.65, 1.0)
    case_target: tuple = (3.36, 0.29, 1.0)
    controllers: tuple = ("mppi", "gradient")
    forecasts: tuple = ("exact", "frozen", "still")
    forecast_horizons: tuple = ()  # forecast study: horizons (steps) to repeat it at
    snapshots: tuple = (5.0, 10.0, 17.5, 25.0)
    # crossing study: also run these controller seeds (run.seed's own run is reused) and
    # report each headline number's spread over them beside the 2D-against-3D difference
    seeds: tuple = ()
    # robustness study: wake files finer than the defaults (a column each; two or more of one
    # dimension add the trend across resolutions; a missing file leaves its column "not run")
    fine_wakes: tuple = ()
    case_max_time: float = 55.0  # robustness study: the case study's time limit (D/U)
    # robustness study: also each wake's own conclusions (the horizon threshold, eta_1 over
    # eta_2), five more crossings per wake, seed and finer wake
    own_conclusions: bool = True
    # robustness study: also the reachability findings (taichinav.analysis.robustness_reach), from
    # maps on a reach_grid grid over reach_region [x0, x1, y0, y1] (D), the first phase
    reachability: bool = True
    reach_grid: tuple = (40, 20)
    reach_region: tuple = (-2.0, 12.0, -4.0, 4.0)

    def validate(self):
        _choice("study.kind", self.kind, ("crossing", "case", "horizon", "bounds",
                                          "spanwise_bound", "controllers", "reach",
                                          "forecast", "robustness"))
        for f in self.forecasts:
            _choice("study.forecasts", f, ("exact", "frozen", "still"))
        for c in self.controllers:
            _choice("study.controllers", c, ("mppi", "gradient", "none"))
        if self.kind == "controllers" and len(self.controllers) < 2:
            raise ConfigError("study.controllers must name at least two controllers to "
                              f"compare, got {list(self.controllers)}")
        for d in self.dims:
            _choice("study.dims", d, (2, 3))
        if any(isinstance(x, bool) or not isinstance(x, int) or x < 0 for x in self.seeds):
            raise ConfigError(f"study.seeds must be non-negative integers, got "
                              f"{list(self.seeds)}")
        if len(self.reach_grid) != 2 or any(isinstance(n, bool) or not isinstance(n, int)
                                            or n < 2 for n in self.reach_grid):
            raise ConfigError(f"study.reach_grid must be [nx, ny], at least 2 nodes each, got "
                              f"{list(self.reach_grid)}")
        r = self.reach_region
        if len(r) != 4 or not (float(r[0]) < float(r[1]) and float(r[2]) < float(r[3])):
            raise ConfigError(f"study.reach_region must be [x0, x1, y0, y1] with x0 < x1 and "
                              f"y0 < y1, got {list(r)}")
        for name in ("horizons", "forecast_horizons"):
            hs = getattr(self, name)
            if any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hs):
                raise ConfigError(f"study.{name} must be positive step counts (integers), "
                                  f"got {list(hs)}")


@dataclass(frozen=True)
class LimitConfig:
    """How the time-optimal limit is solved (taichinav.limit.settings.LimitSettings; costs in
    docs/reachability.md).

    refine: HJ grid steps per wake grid step (1: the wake's nodes; a map at refine 2 costs
    about 4x in 2D and 16x in 3D); 0 (the default) picks 3 for a front (its gaps are
    FRONT_SPACING success radii / refine: 0.0167 D), 2 for the other maps of a 2D wake and 1
    for a 3D wake's maps and for the time to go the controllers read; tolerance: D/U, a T*
    whose measured error exceeds it is reported as not converged; scheme: "weno5" or
    "upwind1"; error_check: solve again at half the resolution to measure each T*'s error
    (about +25% in 2D, +6% in 3D);
    certify: fly a certificate for every reached row of a map (from a start the optimal path
    backtracked, to a target the time-optimal feedback): T* is never later than a flight;
    reinit_every: steps between reinitialisations of the forward level set (0: never);
    forward: how a map from a start is solved: "auto" (the default: "front" in 2D, the only
    solve that converges there, and "level_set" in 3D, which has no front), "level_set" or
    "front" (the reached set's boundary tracked as a curve of extremals: no grid to lose
    filaments; 2D only, a 3D map is a level set whatever this says; docs/reachability.md).
    Maps to a target and the controllers' time to go are always level sets.
    wall_check: on a field that slips on the wall ([wake] no_slip = false), a 2D front's
    error also covers how T* depends on the body's size: the front solved twice more with
    the body's wall a quarter grid step out and in; about twice a front map's solve. A path
    that crawls along the wall rides the stored field's slip there, and what it reaches is
    stated as not converged. On a no-slip field (the default) there is nothing to check:
    the field vanishes on the wall the swimmers and the front share, and a wall moved in
    that fixed field would stand in moving fluid (docs/reachability.md).
    """

    refine: int = 0
    tolerance: float = 0.25
    scheme: str = "weno5"
    error_check: bool = True
    certify: bool = True
    reinit_every: int = 0
    forward: str = "auto"
    wall_check: bool = True

    def validate(self):
        _choice("limit.scheme", self.scheme, ("weno5", "upwind1"))
        _choice("limit.forward", self.forward, ("auto", "level_set", "front"))
        _positive("limit.tolerance", self.tolerance)
        if int(self.refine) < 0:
            raise ConfigError(f"limit.refine must be 0 (auto) or a positive integer, got "
                              f"{self.refine}")
        if int(self.reinit_every) < 0:
            raise ConfigError("limit.reinit_every must be 0 (never) or a positive integer")

    def settings(self, dim: int = 2, maps: bool = True, mode: str = "from_start",
                 no_slip: bool = False):
        """The solver's settings (taichinav.limit.settings.LimitSettings) for the maps of a wake of
        `dim` in `mode` ("from_start" or "to_target"; maps=False: the controllers' time to go)
        on a field with its no-slip ghosts or not (no wall check on one that has them).
        What a solve does not use is left at its default, so that a stored limit is found
        again whatever the keys it ignores say (limit.identity)."""
        from .limit.settings import LimitSettings

        front = (dim == 2 and maps and mode == "from_start"
                 and self.forward in ("auto", "front"))
        auto = 3 if front else (2 if dim == 2 and maps else 1)
        refine = int(self.refine) or auto
        return LimitSettings(scheme=self.scheme, refine=refine,
                             tolerance=float(self.tolerance), error_check=bool(self.error_check),
                             certify=bool(self.certify), reinit_every=int(self.reinit_every),
                             forward="front" if front else "level_set",
                             wall_check=(bool(self.wall_check) and not no_slip) or not front)


@dataclass(frozen=True)
class RunConfig:
    seed: int = 0
    batch_size: int = 4096
    output: str = "results/run.h5"


@dataclass(frozen=True)
class ExperimentConfig:
    name: str = "experiment"
    wake: WakeConfig = field(default_factory=WakeConfig)
    swimmer: SwimmerConfig = field(default_factory=SwimmerConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    scenarios: ScenarioConfig = field(default_factory=ScenarioConfig)
    run: RunConfig = field(default_factory=RunConfig)
    study: StudyConfig = field(default_factory=StudyConfig)
    limit: LimitConfig = field(default_factory=LimitConfig)

    def validate(self) -> ExperimentConfig:
        for sec in (self.wake, self.swimmer, self.controller, self.scenarios, self.study,
                    self.limit):
            sec.validate()
        if int(self.run.batch_size) < 1:
            raise ConfigError("run.batch_size must be at least 1")
        return self

    def replace(self, **sections) -> ExperimentConfig:
        """Copy with some keys changed: replace(controller={"horizon": 20})."""
        from .config_toml import _coerce_section

        kw = {}
        for sec, changes in sections.items():
            if not isinstance(changes, dict):
                kw[sec] = changes
                continue
            kw[sec] = dataclasses.replace(getattr(self, sec), **_coerce_section(
                sec, type(getattr(self, sec)), changes))
        return dataclasses.replace(self, **kw).validate()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        return dump_toml(self.to_dict())

    def results_identity(self) -> ExperimentConfig:
        """The config with the keys that cannot change a swimmer's result reset: the batch
        size (random numbers are keyed by scenario row, not batch), the output path, the
        name and the [study] section (a study passes what its variants change through the
        other sections, so extending a sweep keeps its finished files), and the dimension of
        a wake named by one file (the file fixes it; its hash is checked apart), and the
        [limit] keys no swimmer reads: all of them unless the controller descends the time
        to go, and always `forward` (maps from a start only; a map's limit has a file and an
        identity of its own). Two configs with the same identity make the same results file,
        so one may resume the other's (with smaller batches on a machine that may stop,
        larger on a GPU)."""
        wake = self.wake
        if wake.source == "file" and "{dim}" not in wake.path:
            wake = dataclasses.replace(wake, dim=WakeConfig.dim)
        c = self.controller
        limit = (dataclasses.replace(self.limit, forward=LimitConfig.forward)
                 if c.kind == "time_optimal" or c.terminal == "time_to_go" else LimitConfig())
        return dataclasses.replace(
            self, name=ExperimentConfig.name, wake=wake, study=StudyConfig(), limit=limit,
            run=dataclasses.replace(self.run, batch_size=RunConfig.batch_size,
                                    output=RunConfig.output))


_SECTIONS = {"wake": WakeConfig, "swimmer": SwimmerConfig, "controller": ControllerConfig,
             "scenarios": ScenarioConfig, "run": RunConfig, "study": StudyConfig,
             "limit": LimitConfig}


def _choice(key, value, options):
    if value not in options:
        raise ConfigError(f"{key} = {value!r} is not one of {', '.join(map(repr, options))}")


def _positive(key, value):
    if not float(value) > 0:
        raise ConfigError(f"{key} must be positive, got {value!r}")


# reading and writing TOML (taichinav.config_toml), the module's own API
from .config_toml import dump_toml, from_dict, load, loads  # noqa: E402,F401
