"""The time-optimal limit of a set of scenarios: T* per row, its file, and the map classes.

A reachability config's rows share one anchor: every start heading for one target
(``to_target``: one backward solve gives every start at every release phase) or one start
released at a few phases heading for every target (``from_start``: one forward solve per
phase). :func:`taichinav.limit.solve_rows.compute` returns T* per row as a
:class:`LimitResult`, aligned with the results file of the same scenarios; :func:`write_limit`
/ :func:`read_limit` keep it as ``limit_<dim>d.h5`` beside the results (schema in
docs/file-formats.md), reused while its identity (solve_rows.identity) is unchanged.

Row classes (:func:`classes`): 1 reached by MPC, 2 reachable (T* <= max_time) but missed by
MPC, 3 unreachable within the time allowed; 0 while the MPC row is still running.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .. import dimscales
from ..paths import atomic_output
from .settings import error_margin

FORMAT = "taichinav.limit"
VERSION = 1

CLASS_NAMES = {0: "running", 1: "reached by MPC", 2: "reachable, missed by MPC",
               3: "unreachable in the time allowed"}
REACHED_BY_MPC, MISSED_BY_MPC, UNREACHABLE = 1, 2, 3


class LimitError(ValueError):
    """The limit cannot be computed for these scenarios (one sentence)."""


@dataclass
class LimitResult:
    """T* (D/U, inf: not within max_time + margin) of each scenario row, and provenance.

    t_star : (N,) float64; group : (N,) int32 (release phase); margin : the heuristic error
    at max_time (D/U, settings.error_margin): how far beyond max_time the solves look;
    solve_horizon : max_time + margin (D/U)
    t_star_error : (N,) float64, D/U: each T*'s measured error (settings.t_star_error: the same
        solve at half the resolution; inf where the two disagree on reachability), or the
        heuristic margin where no check ran
    certificate_time : (N,) float64 or None, D/U: the arrival of the flown optimal path
        (from a start: backtracked, taichinav.limit.certificates; to a target: the
        time-optimal feedback, taichinav.limit.certificates_feedback; inf where it missed or
        none was flown)
    certificate_controls : (N, n_steps, dim) float32 or None, U: its controls, one per
        plant step of certificate_dt from the release; certificate_steps (N,) how many;
        certificate_beat (N,) bool: the flight beat the solved T* by more than its error (T*
        is then the flight's); certificate_late (N,) bool, to a target: the feedback's flight
        arrived later than the solved T* by more than its error and the tolerance, or not at
        all (the backward solve is early there, where the optimal path grazes the target
        disk: docs/reachability.md); T* is then the flight's and its error the gap
    """

    t_star: np.ndarray
    group: np.ndarray
    mode: str
    anchor: np.ndarray
    max_time: float
    margin: float
    solve_horizon: float
    identity: str
    attrs: dict = field(default_factory=dict)
    t_star_error: np.ndarray = None
    certificate_time: np.ndarray = None
    certificate_controls: np.ndarray = None
    certificate_steps: np.ndarray = None
    certificate_beat: np.ndarray = None
    certificate_late: np.ndarray = None

    def __post_init__(self):
        if self.t_star_error is None:  # a file from before the error check: the heuristic
            t = np.where(np.isfinite(self.t_star), self.t_star, self.max_time)
            self.t_star_error = (np.asarray(self.margin_at(t), float)
                                 if "grid_spacing" in self.attrs and "bounds" in self.attrs
                                 else np.full(len(self.t_star), float(self.margin)))

    def take_certificates(self) -> None:
        """T* is never later than a flown arrival within max_time (an admissible path):
        where a certificate arrives earlier, T* takes its time. Where it beats T* by more
        than the measured error (the solve late there beyond what its check saw),
        certificate_beat marks the row, its error becomes at least the gap and it is never
        called converged.

        To a target the flight is the time-optimal feedback on the map's own time to go,
        which realises that time to go wherever it is right; its arrival is the other side of
        a bracket. Where it comes later than T*, T*'s error becomes at least the gap. Where
        the gap exceeds the error and the tolerance (or the flight never arrives),
        certificate_late marks the row and T* takes the flight's time (an achieved arrival;
        a flight that never arrives leaves T* and an infinite error): the backward solve is
        early there, where the optimal path passes within a grid cell or two of the target
        disk before it arrives, a jump in the time to go that every grid smears (measured
        against the converged forward front: docs/reachability.md). Idempotent (read_limit
        applies it to every file)."""
        if self.certificate_time is None:
            return
        c = np.asarray(self.certificate_time, float)
        t = np.asarray(self.t_star, float).copy()
        err = np.asarray(self.t_star_error, float).copy()
        with np.errstate(invalid="ignore"):
            earlier = (c <= self.max_time) & (c < t)
            beat = earlier & np.isfinite(t) & (c < t - err)
            late = np.zeros(len(t), bool)
            if self.mode == "to_target":
                flown = t <= self.max_time
                gap = np.where(flown & (c > t), c - t, 0.0)  # inf where the flight missed
                late = flown & (gap > np.maximum(err, self.tolerance))
                err = np.maximum(err, gap)
                t = np.where(late & np.isfinite(c), c, t)
        err[beat] = np.maximum(t[beat] - c[beat], self.tolerance * 1.000001)
        self.t_star = np.where(earlier, c, t)
        self.t_star_error = err
        self.certificate_beat = beat | (np.asarray(self.certificate_beat, bool)
                                        if self.certificate_beat is not None else False)
        self.certificate_late = late | (np.asarray(self.certificate_late, bool)
                                        if self.certificate_late is not None else False)

    def margin_at(self, t) -> np.ndarray:
        """The heuristic error (D/U) of arrival times t (settings.error_margin)."""
        return error_margin(self.attrs["grid_spacing"], self.attrs["bounds"], np.asarray(t))

    @property
    def tolerance(self) -> float:
        return float(self.attrs.get("tolerance", 0.25))

    def converged(self) -> np.ndarray:
        """(N,) bool: rows whose T* has a measured error within the tolerance."""
        return np.asarray(self.t_star_error) <= self.tolerance

    def certified_unreachable(self) -> np.ndarray:
        """(N,) bool: rows whose target the limit rules out beyond doubt (T* beyond max_time
        by more than its error, at both resolutions): rolling them out cannot reach it."""
        with np.errstate(invalid="ignore"):
            return (self.t_star > self.max_time) & (self.t_star - self.t_star_error
                                                    > self.max_time)


def certificate_summary(lim: LimitResult) -> dict:
    """The certificates against T* at the rows reachable within max_time
    (certificates.summarise), and how many beat the T* the solve itself gave."""
    from .certificates import summarise

    if lim.certificate_time is None:
        return {}
    t = lim.t_star
    out = summarise(lim.certificate_time, t, lim.t_star_error, (t <= lim.max_time) & (t > 0))
    out["before_solved_t_star"] = (int(np.sum(lim.certificate_beat))
                                   if lim.certificate_beat is not None else 0)
    out["after_solved_t_star"] = (int(np.sum(lim.certificate_late))
                                  if lim.certificate_late is not None else 0)
    return out


def error_summary(lim: LimitResult) -> dict:
    """How converged the limit is: the share of rows within the tolerance, and the measured
    error's median and 99th percentile over the reachable rows (D/U)."""
    reach = lim.t_star <= lim.max_time
    err = np.asarray(lim.t_star_error)[reach]
    fin = err[np.isfinite(err)]
    return {"tolerance": lim.tolerance, "converged_fraction": float(lim.converged().mean()),
            "reachable_unsettled": int((~np.isfinite(err)).sum()),
            "error_median": float(np.median(fin)) if len(fin) else None,
            "error_p99": float(np.percentile(fin, 99)) if len(fin) else None}


def classes(status: np.ndarray, t_star: np.ndarray, max_time: float) -> np.ndarray:
    """(N,) uint8 map classes from MPC statuses and T* (see the module docstring)."""
    out = np.where(np.asarray(t_star) <= max_time, MISSED_BY_MPC, UNREACHABLE).astype(np.uint8)
    out[status == 1] = REACHED_BY_MPC
    out[status == 0] = 0
    return out


def compare(status, nav_time, lim: LimitResult, mask=None) -> dict:
    """How MPC's map compares with the limit on a set of rows: fractions reachable (limit)
    and reached (MPC), the share of the reachable that MPC reaches, N_T / T* where both
    arrive, and the rows where MPC beat the limit by more than its margin (violations)."""
    mask = np.ones(len(status), bool) if mask is None else mask
    st, nt, ts = status[mask], nav_time[mask], lim.t_star[mask]
    err = np.asarray(lim.t_star_error)[mask]
    reachable = ts <= lim.max_time
    reached = st == 1
    ratio = nav_time_ratio(st, nt, ts)
    out = {"n": int(mask.sum()), "reachable_limit": float(reachable.mean()),
           "reached_mpc": float(reached.mean()),
           "mpc_share_of_reachable": float((reached & reachable).sum() / max(reachable.sum(),
                                                                             1)),
           "missed_by_mpc": float((reachable & ~reached).mean()),
           "violations": int((reached & np.isfinite(ts)
                              & (nt < np.where(np.isfinite(ts), ts - err, -np.inf))).sum()),
           "margin": lim.margin}
    out.update(ratio_stats(ratio))
    if reachable.any():
        out["t_star_median"] = float(np.median(ts[reachable]))
    return out


def nav_time_ratio(status, nav_time, t_star) -> np.ndarray:
    """N_T / T* of the rows MPC reached that the limit puts at a positive finite time."""
    both = (status == 1) & np.isfinite(t_star) & (t_star > 0)
    return nav_time[both] / t_star[both]


def ratio_stats(ratio) -> dict:
    """Median and quartiles of N_T / T* ({} when no row has one)."""
    if not len(ratio):
        return {}
    return {"ratio_median": float(np.median(ratio)),
            "ratio_quartiles": [float(np.percentile(ratio, 25)),
                                float(np.percentile(ratio, 75))]}


def below_speed_bound(ttg, wake, bounds) -> dict:
    """The nodes of a backward time to go (maps.TimeToGoMap) below a straight line to the target
    at the largest flow speed of the wake plus the largest swimmer speed |eta|: no path is that
    fast, so such a value is a spurious target. Returns their count (it must be 0), the
    node-slices checked and how far below the worst lies (D/U)."""
    axes = [np.asarray(wake.x), np.asarray(wake.y)] + ([np.asarray(wake.z)] if wake.dim == 3
                                                       else [])
    sep = [g - c for g, c in zip(np.meshgrid(*axes, indexing="ij"), ttg.target)]
    if wake.dim == 3 and wake.span_periodic:
        sep[2] = sep[2] - np.round(sep[2] / wake.span) * wake.span
    dist = np.sqrt(sum(e * e for e in sep))
    speed = float(np.sqrt((np.asarray(wake.velocity) ** 2).sum(-1)).max()
                  + np.linalg.norm(bounds))
    fluid = (np.asarray(wake.solid) == 0 if wake.solid is not None
             else np.ones(dist.shape, bool))[None]
    floor = (np.maximum(dist - ttg.radius, 0.0) / speed)[None]
    return {"nodes_below_speed_bound": int(((ttg.tau < floor - 1e-3) & fluid).sum()),
            "node_slices": int(fluid.sum()) * len(ttg.tau),
            "worst_below": float(np.max(floor - ttg.tau, where=fluid, initial=0.0))}


def write_limit(path, lim: LimitResult) -> Path:
    """Write a limit file atomically (schema: docs/file-formats.md)."""
    path = Path(path)
    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["version"] = VERSION
        f.attrs["mode"] = lim.mode
        f.attrs["anchor"] = lim.anchor
        f.attrs["max_time"] = lim.max_time
        f.attrs["margin"] = lim.margin
        f.attrs["solve_horizon"] = lim.solve_horizon
        f.attrs["identity"] = lim.identity
        for k, v in lim.attrs.items():
            f.attrs[k] = v
        f.create_dataset("t_star", data=lim.t_star)
        f.create_dataset("t_star_error", data=lim.t_star_error)
        f.create_dataset("group", data=lim.group)
        if lim.certificate_time is not None:
            f.create_dataset("certificate_time", data=lim.certificate_time)
            f.create_dataset("certificate_steps", data=lim.certificate_steps)
            for name in ("certificate_beat", "certificate_late"):
                flag = getattr(lim, name)
                f.create_dataset(name, data=np.asarray(
                    flag if flag is not None else np.zeros(len(lim.t_star)), np.uint8))
            f.create_dataset("certificate_controls", data=lim.certificate_controls,
                             compression="gzip", shuffle=True,
                             chunks=(min(len(lim.t_star), 256),
                                     *lim.certificate_controls.shape[1:]))
        dimscales.dimension(f, "swimmer", len(lim.t_star))  # the rows of the results file
        names = ["t_star", "t_star_error", "group"]
        if lim.certificate_time is not None:
            names += ["certificate_time", "certificate_steps", "certificate_beat",
                      "certificate_late"]
            dimscales.dimension(f, "step", lim.certificate_controls.shape[1])
            dimscales.axis_labels(f, lim.certificate_controls.shape[2])
            dimscales.label(f, "certificate_controls", ("swimmer", "step", "axis"))
        for name in names:
            dimscales.label(f, name, ("swimmer",))
    return path


def add_classes(path, status: np.ndarray) -> None:
    """Store the map classes of a finished MPC run in its limit file."""
    with h5py.File(path, "a") as f:
        c = classes(status, f["t_star"][()], float(f.attrs["max_time"]))
        if "class" in f:
            del f["class"]
        f.create_dataset("class", data=c)
        if "swimmer" in f:
            dimscales.label(f, "class", ("swimmer",))


def read_limit(path, controls: bool = False) -> LimitResult:
    """A limit file (schema: docs/file-formats.md); the certificates' control sequences
    (large) only with controls=True."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise LimitError(f"{path}: not a readable limit file ({e})") from None
    with f:
        if f.attrs.get("format") != FORMAT or int(f.attrs.get("version", -1)) != VERSION:
            raise LimitError(f"{path}: not a taichinav limit file of version {VERSION}")
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        opt = {k: f[k][()] for k in ("t_star_error", "certificate_time", "certificate_steps")
               if k in f}
        for name in ("certificate_beat", "certificate_late"):
            if name in f:
                opt[name] = f[name][()].astype(bool)
        if controls and "certificate_controls" in f:
            opt["certificate_controls"] = f["certificate_controls"][()]
        lim = LimitResult(t_star=f["t_star"][()], group=f["group"][()], **opt,
                          mode=str(attrs.pop("mode")), anchor=np.asarray(attrs.pop("anchor")),
                          max_time=float(attrs.pop("max_time")),
                          margin=float(attrs.pop("margin")),
                          solve_horizon=float(attrs.pop("solve_horizon")),
                          identity=str(attrs.pop("identity")), attrs=attrs)
    lim.take_certificates()  # a file written before the rule took only the beating flights
    return lim


def cached(path, ident: str) -> LimitResult | None:
    """The limit stored at `path` if it exists and has this identity, else None."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        lim = read_limit(path)
    except LimitError:
        return None
    return lim if lim.identity == ident else None
