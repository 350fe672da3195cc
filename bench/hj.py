"""Time-optimal limit (HJ level sets): wall time and node-updates/s of a forward map.

    python bench/hj.py [--threads N] [--arch cpu] [--quick] [--max-time 40] [--repeat 3]
    python bench/hj.py --converge     # the 2D map at refine 1 and 2 against refine 4
    python bench/hj.py --front        # the front-tracking map at refine 1 to 4 against 8
    python bench/hj.py --converge-backward   # the 2D time to go at refine 0.5, 1 against 2
    python bench/hj.py --backward-front 300  # the 2D time to go (and its flights) against fronts
    python bench/hj.py --wall --stored   # the front with its wall h/4 out, on it, h/4 in, on
                                         # the stored field (which slips on the wall)

Cases: the 2D forward map on the default 2D wake's grid (281 x 161, 0.05 D) from the case
start (4.34, -2.65) to 40 D/U; the 2D backward time to go to the case target (3.36, 0.29)
over one shedding period of departures; a 3D forward map on a 141 x 81 x 40 grid (0.1 D):
the default 3D wake when it is cached, else the analytic karman3d street on that grid (the
JSON says which). The default wakes carry the no-slip ghosts the swimmers fly in by default
([wake] no_slip); --stored takes them as stored. The 2D forward map is solved --repeat
times and the fastest reported (all are in wall_seconds_each): on a shared 2-core machine
one solve's time varies by 20%.
A node-update is one node advanced by one TVD-RK3 step (three stages).
The 2D case also reports how far the forward and backward solves disagree on five pairs;
a 3D backward solve to a target beside the body follows the 3D map. Both backward cases
count the nodes whose time to go beats a straight line at the largest flow plus swimmer
speed (nodes_below_speed_bound: it must be 0).
Prints one JSON object per case and writes them all to bench/results/hj.json.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from taichinav.limit.tstar import below_speed_bound
from taichinav.provenance import cpu_model

CASE_START = (4.34, -2.65, 1.0)
CASE_TARGET = (3.36, 0.29, 1.0)
PAIRS = ((3.36, 0.29), (8.0, 2.0), (1.0, -1.0), (10.0, -3.0), (6.0, 0.5))


STORED = False  # --stored: the wake as stored, not with its no-slip ghosts (the plant's)


def _wake(dim: int, allow_generate: bool):
    from taichinav.navigation.run_loop import load_wake_cached
    from taichinav.paths import data_dir
    from taichinav.wake import analytic
    from taichinav.wake.defaults import default_wake

    cached = data_dir() / "wakes" / f"cylinder{dim}d_re300.h5"
    if cached.exists() or (dim == 2 and allow_generate):
        path = default_wake(dim, 300.0, progress=True)
        wake = load_wake_cached(path, no_slip=not STORED)[0]
        how = "as stored" if STORED else "with its no-slip ghosts"
        return wake, f"default LBM {dim}D wake ({path.name}, {how})"
    return analytic.karman3d(), "analytic karman3d street (no default 3D wake cached)"


def forward_case(dim, wake, label, max_time, threads, arch, repeat=1):
    from taichinav.limit.hj import Limit
    from taichinav.navigation.field import to_device
    from taichinav.navigation.scenarios import phase_origin

    field = to_device(wake)
    lim = Limit(field, (0.9, 0.2, 0.5)[:dim])
    t0 = phase_origin(wake) if len(wake.t) > 1 else 0.0
    start = np.asarray(CASE_START[:dim])
    lim.from_start(start, t0, 0.5, 1 / 3)  # compile
    walls = []
    for _ in range(repeat):  # the fastest of a few: the others wait on the machine
        am = lim.from_start(start, t0, max_time, 1 / 3)
        walls.append(am.wall_seconds)
    am.wall_seconds = min(walls)
    nodes = int(np.prod(am.arrival.shape))
    reached = np.isfinite(am.arrival)
    out = {"what": f"HJ forward map ({dim}D), HJ-WENO5 + TVD-RK3, cfl {lim.settings.cfl}",
           "wake": label, "grid": list(am.arrival.shape), "spacing": list(lim.spacing),
           "max_time": max_time, "steps": am.steps, "nodes": nodes,
           "wall_seconds": am.wall_seconds, "wall_seconds_each": walls,
           "node_updates_per_s": nodes * am.steps / am.wall_seconds,
           "reached_node_fraction": float(reached.mean()),
           "median_arrival": float(np.median(am.arrival[reached])) if reached.any() else None,
           "margin": lim.margin, "arch": arch, "threads": threads, "cpu": cpu_model()}
    return out, lim, am, t0


def backward_case(lim, wake, t0, max_time, threads, arch, am):
    from taichinav.navigation.scenarios import shedding_period

    period = shedding_period(wake)
    ttg = lim.to_target(np.asarray(CASE_TARGET[:2]), t0, t0 + period, max_time, 1 / 3)
    nodes = int(np.prod(ttg.tau.shape[1:]))
    fwd = am.at(np.asarray(PAIRS, float))
    bwd = []
    for p in PAIRS:
        bwd.append(float(lim.to_target(np.asarray(p), t0, t0, max_time, 1 / 3)
                         .at(np.asarray([CASE_START[:2]]), t0)[0]))
    bwd = np.asarray(bwd)
    both = np.isfinite(fwd) & np.isfinite(bwd)
    return {"what": "HJ backward time to go (2D), one period of departures",
            "grid": list(ttg.tau.shape[1:]), "departures": [float(ttg.s[0]), float(ttg.s[-1])],
            "slices": int(ttg.tau.shape[0]), "steps": ttg.steps,
            "wall_seconds": ttg.wall_seconds,
            "node_updates_per_s": nodes * ttg.steps / ttg.wall_seconds,
            "time_to_go_bytes_per_target": int(ttg.tau.nbytes),
            "bytes_per_slice": int(ttg.tau[0].nbytes),
            "pairs": [list(p) for p in PAIRS], "t_star_forward": fwd.tolist(),
            "t_star_backward": bwd.tolist(),
            "max_abs_difference": float(np.abs(fwd[both] - bwd[both]).max()) if both.any()
            else None, **below_speed_bound(ttg, wake, lim.bounds), "arch": arch,
            "threads": threads, "cpu": cpu_model()}


def backward_3d_case(lim, wake, label, max_time, threads, arch):
    """The 3D backward time to go to a target beside the cylinder (a crossing target,
    (1.12, 1.44, 0.70)), one departure, and its check against the speed bound."""
    from taichinav.navigation.scenarios import phase_origin

    t0 = phase_origin(wake)
    target = np.array([1.12, 1.44, 0.70])
    ttg = lim.to_target(target, t0, t0, max_time, 1 / 3)
    nodes = int(np.prod(ttg.tau.shape[1:]))
    return {"what": "HJ backward time to go (3D), one departure, target beside the body",
            "wake": label, "grid": list(ttg.tau.shape[1:]), "target": target.tolist(),
            "steps": ttg.steps, "wall_seconds": ttg.wall_seconds,
            "node_updates_per_s": nodes * ttg.steps / ttg.wall_seconds,
            **below_speed_bound(ttg, wake, lim.bounds), "arch": arch, "threads": threads,
            "cpu": cpu_model()}


def _against_finest(t, refines, max_time):
    """Each coarser solve of {refine: T*} against the finest: the shares of the targets both
    call reachable whose T* differs by more than 0.25 and 1 D/U (and within 0.25),
    reachable-or-not agreement, and how honest the measured error is (each against the one
    at half its resolution: of the rows it settles within 0.25 D/U, the share the finest puts
    further)."""
    from taichinav.limit.settings import t_star_error

    ref = t[refines[-1]]
    cases = []
    for i, k in enumerate(refines[:-1]):
        both = np.isfinite(t[k]) & np.isfinite(ref)
        d = np.abs(t[k] - ref)[both]
        case = {"refine": k, "off_by_0.25": float((d > 0.25).mean()),
                "within_0.25": float((d <= 0.25).mean()), "off_by_1": float((d > 1).mean()),
                "reachable_agree": float((np.isfinite(t[k]) == np.isfinite(ref)).mean())}
        if i > 0:  # the error check: against the solve at half the resolution
            half = k / 2 if k / 2 in t else refines[i - 1]
            err = t_star_error(t[k], t[half], max_time)
            true = t_star_error(t[k], ref, max_time)
            either = np.isfinite(t[k]) | np.isfinite(ref)
            settled = (err <= 0.25) & either
            case["settled_fraction_of_reachable"] = float(settled.sum() / max(either.sum(), 1))
            case["settled_but_off_by_0.25"] = float((true[settled] > 0.25).mean())
        cases.append(case)
    return cases


def _refinement_sweep(wake, label, what, solve, refines, max_time, threads, arch, **extra):
    """One 2D limit solved at each refinement on the reach_start grid's 200 x 100 nodes:
    solve(lim, t0, nodes) gives T* there. Wall times, and each coarser solve against the
    finest (_against_finest)."""
    from taichinav.limit.hj import Limit
    from taichinav.limit.settings import LimitSettings
    from taichinav.navigation.field import to_device
    from taichinav.navigation.scenarios import phase_origin

    field = to_device(wake)
    t0 = phase_origin(wake)
    X, Y = np.meshgrid(np.linspace(-2, 12, 200), np.linspace(-4, 4, 100), indexing="ij")
    nodes = np.c_[X.ravel(), Y.ravel()]
    t, walls = {}, {}
    for k in refines:
        ts, walls[k] = solve(Limit(field, (0.9, 0.2), LimitSettings(refine=k)), t0, nodes)
        t[k] = np.where(ts <= max_time, ts, np.inf)
    return {"what": what, "wake": label, **extra, "nodes": len(nodes), "max_time": max_time,
            "reference_refine": refines[-1], "arch": arch, "threads": threads,
            "cpu": cpu_model(),
            "cases": [dict(c, wall_seconds=walls[c["refine"]])
                      for c in _against_finest(t, refines, max_time)],
            "reference_wall_seconds": walls[refines[-1]]}


def convergence_case(wake, label, max_time, threads, arch, refines=(1, 2, 4)):
    """The 2D forward map from the case start at phase 0 at each refinement, against the
    finest: the share of the targets both call reachable whose T* differs by more than 0.25
    and 1 D/U, reachable-or-not agreement, and how honest the measured error (each solve
    against the one at half its resolution) is (_against_finest)."""
    def solve(lim, t0, targets):
        am = lim.from_start(np.asarray(CASE_START[:2]), t0, max_time, 1 / 3)
        return am.at(targets), am.wall_seconds

    return _refinement_sweep(
        wake, label, "HJ forward map (2D): convergence against the finest refinement", solve,
        refines, max_time, threads, arch)


def backward_convergence_case(wake, label, max_time, threads, arch, refines=(0.5, 1, 2)):
    """The 2D backward time to go to the case target for one departure at phase 0 (what
    MPC plans with and the time_optimal controller flies), at each refinement, against the
    finest, at the reach_start grid's nodes as starts (_against_finest)."""
    target = np.asarray(CASE_TARGET[:2])

    def solve(lim, t0, starts):
        ttg = lim.to_target(target, t0, t0, max_time, 1 / 3)
        return ttg.at(starts, t0), ttg.wall_seconds

    return _refinement_sweep(
        wake, label, "HJ backward time to go (2D): convergence against the finest refinement",
        solve, refines, max_time, threads, arch, target=list(CASE_TARGET[:2]))


def backward_front_case(wake, label, max_time, threads, arch, n_starts=100, seed=0):
    """The 2D time to go to the case target for one departure at phase 0, at refine 1 (what
    the controllers fly), the time-optimal feedback flown on it (the time_optimal
    controller's arrivals), at refine 2 (a to_target map's default), and refine 2 with its flown
    certificates under the map's rule (LimitResult.take_certificates: the time-optimal
    feedback's flight brackets T*), against the converged forward limit: the front at
    refine 3 from each of n_starts starts drawn from the reach_start grid's nodes that either
    backward solve reaches. Per case: the share within 0.25 D/U of the front, the rows later
    and earlier by more, the share called converged and how many of those are off by more
    than 0.25 D/U, and the share whose stated error covers the front's time. Where the
    refine 2 solve is earlier than the front by more than 0.25 D/U, the forward level set
    from that start at refine 1 (the same scheme forward) and the feedback flight's closest
    pass to the target disk before it arrives (a grazing pass: docs/reachability.md)."""
    import time

    from taichinav.limit.certificates_feedback import certify_to_target
    from taichinav.limit.front import front_solver
    from taichinav.limit.hj import Limit
    from taichinav.limit.settings import LimitSettings, t_star_error
    from taichinav.limit.tstar import LimitResult
    from taichinav.navigation.field import to_device
    from taichinav.navigation.scenarios import phase_origin

    field = to_device(wake)
    t0 = phase_origin(wake)
    target, r = np.asarray(CASE_TARGET[:2]), 1 / 3
    X, Y = np.meshgrid(np.linspace(-2, 12, 200), np.linspace(-4, 4, 100), indexing="ij")
    nodes = np.c_[X.ravel(), Y.ravel()]
    t, walls = {}, {}
    for k in (1, 2):
        lim = Limit(field, (0.9, 0.2), LimitSettings(refine=k))
        ttg = lim.to_target(target, t0, t0, max_time, r, keep_until=t0 + max_time)
        t[k], walls[k] = ttg.at(nodes, t0), ttg.wall_seconds
        if k == 1:  # the time_optimal controller's own flights, on the controllers' tau
            t["flights_1"] = certify_to_target(
                ttg, field, nodes, np.full(len(nodes), t0), (0.9, 0.2), r, max_time,
                t_star=np.where(t[1] <= max_time, t[1], np.inf)).nav_time
    err = {1: np.zeros(len(nodes)), 2: t_star_error(t[2], t[1], max_time),
           "flights_1": np.zeros(len(nodes))}
    w = time.perf_counter()
    cert = certify_to_target(ttg, field, nodes, np.full(len(nodes), t0), (0.9, 0.2), r,
                             max_time, t_star=np.where(t[2] <= max_time, t[2], np.inf))
    walls["certificates"] = time.perf_counter() - w
    lr = LimitResult(t_star=t[2].copy(), group=np.zeros(len(nodes), np.int32),
                     mode="to_target", anchor=target, max_time=max_time, margin=0.0,
                     solve_horizon=max_time, identity="{}", attrs={"tolerance": 0.25},
                     t_star_error=err[2].copy(), certificate_time=cert.nav_time)
    lr.take_certificates()
    t["map"], err["map"] = lr.t_star, lr.t_star_error
    rng = np.random.default_rng(seed)
    pick = rng.choice(np.flatnonzero(np.isfinite(t[1]) | np.isfinite(t[2])), n_starts,
                      replace=False)
    fs = front_solver(field, (0.9, 0.2), LimitSettings(forward="front", refine=3), r)
    ref = np.full(n_starts, np.inf)
    w = time.perf_counter()
    for j, i in enumerate(pick):
        fa = fs.from_start(nodes[i], t0, max_time, target[None], (r,))
        ref[j] = fa.t_star[0][0]
    walls["fronts"] = time.perf_counter() - w
    ref = np.where(ref <= max_time, ref, np.inf)
    # where the backward solve is earlier than the front: the same scheme forward from the
    # start, and how close the flight passed the target disk before it arrived
    fwd = Limit(field, (0.9, 0.2), LimitSettings(refine=1, error_check=False))
    with np.errstate(invalid="ignore"):
        early = np.flatnonzero(t[2][pick] < ref - 0.25)
    flown = certify_to_target(ttg, field, nodes[pick], np.full(n_starts, t0), (0.9, 0.2), r,
                              max_time, t_star=np.where(t[2][pick] <= max_time, 0.0, np.inf),
                              keep_paths=True)
    passes = closest_passes(flown.path, target, r)
    early_rows = [{"start": nodes[pick[j]].round(3).tolist(), "level_set_2": float(t[2][pick[j]]),
                   "level_set_1": float(t[1][pick[j]]), "flight": float(cert.nav_time[pick[j]]),
                   "front_3": float(ref[j]),
                   "forward_level_set_1": float(fwd.from_start(nodes[pick[j]], t0, max_time, r)
                                                .at(target[None])[0]),
                   "closest_pass": float(passes[j])} for j in early]
    cases = []
    for k in (1, "flights_1", 2, "map"):
        tk = np.where(t[k][pick] <= max_time, t[k][pick], np.inf)
        ek = np.asarray(err[k], float)[pick]
        both = np.isfinite(tk) & np.isfinite(ref)
        with np.errstate(invalid="ignore"):
            d = (tk - ref)[both]
        solve = k in (2, "map")  # the others state no error
        conv = (ek <= 0.25)[both] if solve else np.zeros(both.sum(), bool)
        cases.append({"solve": k, "within_0.25": float((np.abs(d) <= 0.25).mean()),
                      "off_by_1": float((np.abs(d) > 1).mean()),
                      "later_by_0.25": int((d > 0.25).sum()),
                      "earlier_by_0.25": int((d < -0.25).sum()),
                      "median_minus_front": float(np.median(d)),
                      "converged": float(conv.mean()) if solve else None,
                      "converged_off_by_0.25": int((conv & (np.abs(d) > 0.25)).sum()),
                      "error_covers_front": (float((np.abs(d) <= ek[both] + 0.05).mean())
                                             if solve else None),
                      "reachable_agree": float((np.isfinite(tk) == np.isfinite(ref)).mean()),
                      "wall_seconds": walls.get(k)})
    reach2 = t[2] <= max_time
    fin = np.isfinite(passes)
    with np.errstate(invalid="ignore"):
        ok = np.abs(t[2][pick] - ref) <= 0.1
    return {"what": "HJ backward time to go (2D) against the forward front from sampled "
            "starts", "wake": label, "target": list(CASE_TARGET[:2]), "starts": n_starts,
            "seed": seed, "max_time": max_time, "arch": arch, "threads": threads,
            "cpu": cpu_model(), "cases": cases,
            "certificates": {"flown": int(reach2.sum()),
                             "arrived": int((reach2 & np.isfinite(cert.nav_time)).sum()),
                             "beat_t_star_beyond_error": int(lr.certificate_beat.sum()),
                             "later_beyond_error": int(lr.certificate_late.sum()),
                             "wall_seconds": walls["certificates"]},
            "fronts_wall_seconds": walls["fronts"],
            "closest_pass_within_0.1": {
                "early_rows": [int((passes[early] < 0.1).sum()), len(early)],
                "rows_within_0.1_of_the_front": [int((passes[ok & fin] < 0.1).sum()),
                                                 int(ok.sum())]},
            "earlier_than_the_front": early_rows}


def closest_passes(path, target, radius):
    """Each flown path's ((n, steps + 1, dim) D, NaN after its end) closest pass to the
    target disk (D outside it) at a local minimum of the distance before it enters the disk;
    inf where none."""
    d = np.hypot(*(np.asarray(path, float)[..., :2] - np.asarray(target)[:2]).transpose(2, 1, 0))
    d = d - radius  # (steps + 1, n)
    d = np.where(np.isnan(d), -1.0, d)
    inside = np.maximum.accumulate(d <= 0, axis=0)  # from the first entry on
    d = np.where(inside, -1.0, d)
    mins = (d[1:-1] <= d[:-2]) & (d[1:-1] < d[2:]) & (d[1:-1] > 0)
    return np.where(mins.any(0), np.where(mins, d[1:-1], np.inf).min(0), np.inf)


def _signed(t, ref):
    """How many targets both reach t puts later, and earlier, than ref by over 0.25 D/U."""
    both = np.isfinite(t) & np.isfinite(ref)
    d = t[both] - ref[both]
    return {"later_by_0.25": int((d > 0.25).sum()), "earlier_by_0.25": int((d < -0.25).sum())}


def front_case(wake, label, max_time, threads, arch, refines=(1, 1.5, 2, 3, 4, 8)):
    """The 2D forward map by front tracking (limit.forward = "front") from the case start at
    phase 0 on the reach_start grid, to max_time + 2.5 D/U, at each refinement: wall time,
    the front's largest size, and against the finest front the same shares as
    convergence_case; the refine 2 front refined after every step instead of every round of
    SUBSTEPS steps (what rounds buy and cost); then the level set at refine 2 (the default)
    against the finest front: how many targets the level set puts earlier by more than
    0.25 D/U (the front lost a path there, or the level set leaked) and later (a filament the
    grid lost)."""
    from taichinav.limit.certificates import certify
    from taichinav.limit.front import front_solver
    from taichinav.limit.hj import Limit
    from taichinav.limit.settings import LimitSettings
    from taichinav.navigation.field import to_device
    from taichinav.navigation.scenarios import phase_origin

    field = to_device(wake)
    t0 = phase_origin(wake)
    X, Y = np.meshgrid(np.linspace(-2, 12, 200), np.linspace(-4, 4, 100), indexing="ij")
    targets = np.c_[X.ravel(), Y.ravel()]
    start = np.asarray(CASE_START[:2])
    t, raw, walls, points = {}, {}, {}, {}
    for k in refines:
        fs = front_solver(field, (0.9, 0.2), LimitSettings(refine=k, forward="front"), 1 / 3)
        fs.from_start(start, t0, 0.2, targets[:10], (1 / 3,))  # compile
        fa = fs.from_start(start, t0, max_time + 2.5, targets, (1 / 3,))
        raw[k] = fa.t_star[0]  # to max_time + 2.5: a flight at max_time is judged fairly
        t[k] = np.where(raw[k] <= max_time, raw[k], np.inf)
        walls[k], points[k] = fa.wall_seconds, fa.max_points
    ref = t[refines[-1]]
    out = {"what": "front-tracking forward map (2D): convergence against the finest front",
           "wake": label, "targets": len(targets), "max_time": max_time,
           "reference_refine": refines[-1], "arch": arch, "threads": threads,
           "cpu": cpu_model(),
           "cases": [dict(c, wall_seconds=walls[c["refine"]], max_points=points[c["refine"]],
                          **_signed(t[c["refine"]], t[refines[-1]]))
                     for c in _against_finest(t, refines, max_time)]}
    out["reference_wall_seconds"] = walls[refines[-1]]
    out["reference_max_points"] = points[refines[-1]]
    out["substeps"] = fs.substeps
    # the front's default map (refine 3) with its error check (refine 1.5)
    out["default_map_with_error_check_wall_seconds"] = walls[3] + walls[1.5]
    # the same refine 2 front refined after every step (one step a round, as before rounds)
    fs = front_solver(field, (0.9, 0.2), LimitSettings(refine=2), 1 / 3)
    fs.substeps, m = 1, fs.substeps
    fa = fs.from_start(start, t0, max_time + 2.5, targets, (1 / 3,))
    fs.substeps = m
    one = np.where(fa.t_star[0] <= max_time, fa.t_star[0], np.inf)
    both = np.isfinite(one) & np.isfinite(ref)
    out["refine_2_one_step_a_round"] = {
        "wall_seconds": fa.wall_seconds, "max_points": fa.max_points,
        "within_0.25": float((np.abs(one - ref)[both] <= 0.25).mean()),
        "reachable_agree": float((np.isfinite(one) == np.isfinite(ref)).mean()),
        **_signed(one, ref)}
    lim = Limit(field, (0.9, 0.2), LimitSettings(refine=2))
    am = lim.from_start(start, t0, max_time, 1 / 3, history_interval=0.05)
    ls = np.where((v := am.at(targets)) <= max_time, v, np.inf)
    both = np.isfinite(ls) & np.isfinite(ref)
    d = ls[both] - ref[both]
    # the level set's flown certificates are admissible paths through the plant: one that
    # arrives before a front's T* (by more than 0.25 D/U) is a path that front missed
    flown = certify(am, field, targets, (0.9, 0.2), 1 / 3, t_star=ls).nav_time
    out["level_set_refine_2"] = {
        "wall_seconds": am.wall_seconds, "within_0.25": float((np.abs(d) <= 0.25).mean()),
        "earlier_by_0.25": int((d < -0.25).sum()), "later_by_0.25": int((d > 0.25).sum()),
        "only_level_set_reaches": int((np.isfinite(ls) & ~np.isfinite(ref)).sum()),
        "only_front_reaches": int((~np.isfinite(ls) & np.isfinite(ref)).sum()),
        "certificates_arrived": int(np.isfinite(flown).sum()),
        "certificates_before_front_by_0.25": {
            str(k): int(((flown <= max_time) & (flown < raw[k] - 0.25)).sum())
            for k in refines}}
    return out


def wall_case(wake, label, max_time, threads, arch, shifts=(0.25, 0.0, -0.25)):
    """The default 2D map (the front at refine 3 from the case start at phase 0, the
    reach_start grid, 40 D/U) with the body's wall moved by `shifts` of the wake's grid step
    (positive: out, a larger body; 0: the swimmers' own wall, taichinav.wake.wall). Per
    shift: the reachable targets, T* against the swimmers' wall, and the flown certificates
    (the flights keep off the swimmers' wall whatever the front's)."""
    from taichinav.limit.certificates import certify_front
    from taichinav.limit.front import front_solver
    from taichinav.limit.settings import LimitSettings
    from taichinav.navigation.field import to_device
    from taichinav.navigation.scenarios import phase_origin

    field = to_device(wake)
    t0 = phase_origin(wake)
    X, Y = np.meshgrid(np.linspace(-2, 12, 200), np.linspace(-4, 4, 100), indexing="ij")
    targets = np.c_[X.ravel(), Y.ravel()]
    start, radius, dt = np.asarray(CASE_START[:2]), 1 / 3, 0.05
    radii = (radius, 0.7 * radius, 0.4 * radius)
    t, cert, walls = {}, {}, {}
    h = float(wake.spacing[0])
    levels = shifts
    for level in levels:
        fs = front_solver(field, (0.9, 0.2), LimitSettings(refine=3), radius, level * h)
        fs.from_start(start, t0, 0.2, targets[:10], radii)  # compile
        fa = fs.from_start(start, t0, max_time, targets, radii, keep_every=dt)
        t[level] = np.where(fa.t_star[0] <= max_time, fa.t_star[0], np.inf)
        walls[level] = fa.wall_seconds
        cert[level] = certify_front(fs, fa, field, targets, (0.9, 0.2), radius, dt,
                                    t_star=t[level]).nav_time
    ref = t[0.0] if 0.0 in t else t[levels[len(levels) // 2]]
    cases = []
    for level in levels:
        tl = t[level]
        both = np.isfinite(tl) & np.isfinite(ref)
        d = tl[both] - ref[both]
        gain, lose = np.isfinite(tl) & ~np.isfinite(ref), ~np.isfinite(tl) & np.isfinite(ref)
        reach = np.isfinite(tl) & (tl > 0)
        c = {"wall_shift_grid_steps": level, "wall_seconds": walls[level],
             "reachable": int(np.isfinite(tl).sum()),
             "vs_own_wall_within_0.25": float((np.abs(d) <= 0.25).mean()),
             "vs_own_wall_above_1": float((np.abs(d) > 1).mean()),
             "earlier_than_own_wall_by_0.25": int((d < -0.25).sum()),
             "later_than_own_wall_by_0.25": int((d > 0.25).sum()),
             "only_this_reaches": int(gain.sum()), "only_own_wall_reaches": int(lose.sum()),
             "certified_share": float(np.isfinite(cert[level][reach]).mean()),
             "certificates_before_t_star_by_0.25": int((cert[level] < tl - 0.25).sum())}
        for name, m in (("only_this_reaches", gain), ("only_own_wall_reaches", lose)):
            if m.any():
                c[name + "_median_xy"] = np.median(targets[m], 0).round(2).tolist()
        cases.append(c)
    # what bounds what: a flight keeps off the swimmers' wall, admissible for every smaller
    # body, so none may beat the front walled furthest in (it admits the most)
    lowest = t[min(levels)]
    flown = np.fmin.reduce([cert[k] for k in levels])
    _wall_figure(X, Y, t[max(levels)], t[min(levels)], max_time, start)
    return {"what": "the default 2D front with the body's wall moved out and in",
            "wake": label, "targets": len(targets), "max_time": max_time, "refine": 3,
            "arch": arch, "threads": threads, "cpu": cpu_model(), "cases": cases,
            "any_certificate_before_the_widest_wall_by_0.25":
                int((flown < lowest - 0.25).sum())}


def _wall_figure(X, Y, t_in, t_out, max_time, start):
    """bench/results/hj_wall.png: how far the wall's quarter grid step each way moves T* at
    every target (T* with the wall out less T* with it in), and where it moves reachability."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    gap = np.where(np.isfinite(t_in) & np.isfinite(t_out), t_in - t_out, np.nan)
    only = np.isfinite(t_out) & ~np.isfinite(t_in)  # reachable only with the smaller body
    fig, ax = plt.subplots(figsize=(8.5, 4.2), constrained_layout=True)
    ext = (X.min(), X.max(), Y.min(), Y.max())
    im = ax.imshow(gap.reshape(X.shape).T, origin="lower", extent=ext, cmap="magma_r",
                   vmin=0.0, vmax=2.0, aspect="equal", interpolation="nearest")
    ax.imshow(np.where(only, 1.0, np.nan).reshape(X.shape).T, origin="lower", extent=ext,
              cmap=ListedColormap(["tab:blue"]), alpha=0.6, aspect="equal",
              interpolation="nearest")
    ax.add_patch(plt.Circle((0.0, 0.0), 0.5, color="0.6"))
    ax.plot(*start, marker="*", ms=14, mfc="w", mec="k")
    fig.colorbar(im, ax=ax, label="T*(wall h/4 out) - T*(wall h/4 in), D/U")
    n_moved = int((gap > 0.25).sum())
    ax.set_title(f"the body's wall a quarter grid step out and in: T* moves by more than "
                 f"0.25 D/U at {n_moved} targets,\nreachability (within {max_time:g} D/U) at "
                 f"{int(only.sum())} (blue)", fontsize=9)
    ax.set_xlabel("x / D")
    ax.set_ylabel("y / D")
    out = Path(__file__).parent / "results" / "hj_wall.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arch", default="cpu", help="Taichi backend (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    p.add_argument("--max-time", type=float, default=40.0, help="D/U to solve (default 40)")
    p.add_argument("--quick", action="store_true", help="10 D/U and no 3D case")
    p.add_argument("--repeat", type=int, default=3,
                   help="solves of the 2D forward map; the fastest is reported (default 3)")
    p.add_argument("--no-generate", action="store_true",
                   help="do not make the default 2D wake if it is missing (skip the 2D cases)")
    p.add_argument("--converge", action="store_true",
                   help="only the 2D map's convergence: refine 1 and 2 against refine 4 (the "
                   "last takes minutes; docs/reachability.md quotes it)")
    p.add_argument("--converge-backward", action="store_true",
                   help="only the 2D backward time to go's convergence: refine 0.5 and 1 "
                   "against refine 2 (minutes)")
    p.add_argument("--front", action="store_true",
                   help="only the front-tracking 2D map: refine 1, 1.5, 2, 3 and 4 against "
                   "refine 8 (which takes minutes), and the level set against it")
    p.add_argument("--backward-front", type=int, default=0, metavar="N",
                   help="only the 2D backward time to go (refine 1, 2, and 2 with its flown "
                   "certificates, the map's rule) against the forward front from N sampled "
                   "starts (minutes)")
    p.add_argument("--wall", action="store_true",
                   help="the default front with the body's wall h/4 out, on it, h/4 in")
    p.add_argument("--stored", action="store_true",
                   help="the default wakes as stored (their field slips on the wall), not with "
                   "the no-slip ghosts the swimmers fly in by default ([wake] no_slip)")
    p.add_argument("--seed", type=int, default=0, help="--backward-front's sample (default 0)")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "hj.json")
    a = p.parse_args(argv)
    global STORED
    STORED = a.stored
    from taichinav.backend import runtime

    arch = runtime.init(a.arch, threads=a.threads)
    max_time = 10.0 if a.quick else a.max_time
    results = []
    from taichinav.paths import data_dir

    single = [(a.front, "hj_front.json", front_case),
              (a.backward_front, "hj_backward_front.json",
               lambda *c: backward_front_case(*c, a.backward_front, a.seed)),
              (a.converge_backward, "hj_converge_backward.json", backward_convergence_case),
              (a.converge, "hj_converge.json", convergence_case),
              (a.wall, "hj_wall.json", wall_case)]
    for asked, name, case in single:  # the 2D studies of one case each
        if asked:
            wake2, label2 = _wake(2, not a.no_generate)
            r = case(wake2, label2, max_time, a.threads, arch)
            print(json.dumps(r), flush=True)
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.with_name(name).write_text(json.dumps(r, indent=1))
            return
    if not a.no_generate or (data_dir() / "wakes" / "cylinder2d_re300.h5").exists():
        wake2, label2 = _wake(2, not a.no_generate)
        r, lim, am, t0 = forward_case(2, wake2, label2, max_time, a.threads, arch, a.repeat)
        results.append(r)
        print(json.dumps(r), flush=True)
        r = backward_case(lim, wake2, t0, max_time, a.threads, arch, am)
        results.append(r)
        print(json.dumps(r), flush=True)
    if not a.quick:
        wake3, label3 = _wake(3, False)
        r, lim3, *_ = forward_case(3, wake3, label3, max_time, a.threads, arch)
        results.append(r)
        print(json.dumps(r), flush=True)
        r = backward_3d_case(lim3, wake3, label3, max_time, a.threads, arch)
        results.append(r)
        print(json.dumps(r), flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
