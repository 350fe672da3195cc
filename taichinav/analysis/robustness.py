"""The robustness table: each 2D-against-3D conclusion against each check.

Conclusions (README, "What we found"), each a signed number whose sign is the claim:
- 3D reaches more often: success(3D) - success(2D) > 0;
- median N_T lower in 3D: median N_T(3D) - median N_T(2D) < 0 (each over its reached);
- 2D faster pair by pair more often: of the scenarios both reach, the fraction where 2D is
  faster, minus one half, > 0;
- case study, given study.case_max_time (55 D/U): 2D faster, N_T(3D) - N_T(2D) > 0.

and two of each wake's own (the same scenarios at another horizon or other bounds):
- the horizon threshold: success(H) - success(H / 2) > 0 at the paper's H = 10 (T_H about
  0.1 T_p against 0.05 T_p): success arrives between the two;
- eta_1 sets success: the success gained over study.eta_x (at the base eta_2) minus the
  change over study.eta_y (at the base eta_1, its size) > 0.

Checks: the 95% interval of the base run (a bootstrap over start/target pairs) excludes zero;
the sign at every controller seed; the sign on each finer wake of study.fine_wakes (a finer
3D wake against the base 2D wake, a finer 2D wake against the base 3D wake), each with its
own interval. A cell says "holds" (the sign, and where there is one the interval, agree),
"weakens" (the sign agrees but the interval takes in zero, or some seeds disagree), or
"flips" (the sign turns). With two or more finer wakes of one dimension (3D at 16 and 20
cells/D) a last column says whether the conclusion converges with resolution: the last
refinement moves it less than the one before did.
"""

from __future__ import annotations

import numpy as np

from . import metrics as analysis
from . import stats
from .robustness_cells import (
    NOT_RUN,
    cell,
    checks,
    fine_wakes,
    seeds_cell,
    seeds_verdict,
    trend_cell,
    verdict,
)
from .robustness_reach import REACH_ROWS, reach_rows

__all__ = ["markdown", "robustness_study", "seeds_verdict", "verdict"]

# (key, what it claims, the sign that makes it true, the summary key, offset, scale, unit)
CONCLUSIONS = (
    ("reach_3d", "3D reaches more often", +1, "success_3d_minus_2d", 0.0, 100, "points"),
    ("median_nt_3d", "median N_T lower in 3D", -1, "nav_time_median_reached_3d_minus_2d",
     0.0, 1, "D/U"),
    ("faster_2d", "2D faster pair by pair more often", +1, "faster_2d_fraction", 0.5, 100,
     "% - 50"),
    ("case_sign", "case study: 2D faster", +1, "case_delta", 0.0, 1, "D/U"),
)
# each wake's own: (key, claim, sign, unit); the value is in points of success
PER_WAKE = (
    ("horizon", "horizon threshold: success rises from T_H = 0.05 to 0.1 T_p", +1, "points"),
    ("eta1", "eta_1 sets success: its range moves it more than eta_2's", +1, "points"),
)
def _metric(cmp_: dict, key: str, offset: float):
    v = cmp_.get(key)
    ci = cmp_.get(f"{key}_ci")
    if v is None:
        return None, None
    return v - offset, (None if ci is None else [ci[0] - offset, ci[1] - offset])


def _case_delta(nt2: float, nt3: float):
    if np.isfinite(nt2) and np.isfinite(nt3):
        return nt3 - nt2
    if np.isfinite(nt2):
        return np.inf  # only 2D reaches: 2D faster
    if np.isfinite(nt3):
        return -np.inf
    return None


def robustness_study(study) -> None:
    """Run (or reuse) the crossing and the long case study at each seed and on each finer
    wake of study.fine_wakes, then write the table (summary "robustness", robustness.md)."""
    s = study.cfg.study
    seeds = sorted(set(s.seeds) | {int(study.cfg.run.seed)})
    base_seed = int(study.cfg.run.seed)

    def wake_cfg(dim, path=None, seed=base_seed, case=False):
        c = study.config(dim, run={"seed": seed})
        if path is not None:
            c = c.replace(wake={"source": "file", "path": str(path), "dim": dim})
        if case:
            c = study._case_cfg(dim).replace(run={"seed": seed}, wake=c.wake,
                                             swimmer={"max_time": s.case_max_time})
        return c

    def tag(dim, seed, w=None):
        return f"{dim}d" + (f"_seed{seed}" if seed != base_seed else "") + (w.tag if w else "")

    fine = fine_wakes(s.fine_wakes)
    made = [w for w in fine if w.exists]

    def crossing(dim, seed=base_seed, w=None):
        return study.run(f"crossing_{tag(dim, seed, w)}",
                         wake_cfg(dim, w and w.path, seed))

    def case(dim, seed=base_seed, w=None):
        r = study.run(f"case_{tag(dim, seed, w)}",
                      wake_cfg(dim, w and w.path, seed, case=True))
        return float(r.nav_time[0])

    def compare(r2, r3):
        return analysis.compare_2d_3d(r2, r3, period=study.period(3))

    cc = study.cfg.controller
    h_low = max(1, int(cc.horizon) // 2)
    b1, b2, b3 = (float(b) for b in cc.bounds)

    def variant(dim, seed, w, name, **controller):
        return study.run(f"{name}_{tag(dim, seed, w)}",
                         wake_cfg(dim, w and w.path, seed).replace(controller=controller))

    def per_wake(dim, seed=base_seed, w=None):
        """The horizon and bounds contrasts of one wake (with their intervals)."""
        base_run = crossing(dim, seed, w)
        low = variant(dim, seed, w, f"horizon_H{h_low}", horizon=h_low)
        out = {"horizon": stats.success_contrast([low.status, base_run.status],
                                                 base_run.pair, lambda s: s[1] - s[0])}
        ex, ey = sorted(s.eta_x), sorted(s.eta_y)
        runs = [variant(dim, seed, w, f"bounds_{a:g}_{b:g}", bounds=(a, b, b3))
                for a, b in ((ex[0], b2), (ex[-1], b2), (b1, ey[0]), (b1, ey[-1]))]
        out["eta1"] = stats.success_contrast(
            [r.status for r in runs], base_run.pair,
            lambda s: (s[1] - s[0]) - np.abs(s[3] - s[2]))
        return out

    checks_: dict = {}
    base = {d: crossing(d) for d in (2, 3)}
    cmp_base = compare(base[2], base[3])
    case_base = {d: case(d) for d in (2, 3)}
    cmp_base["case_delta"] = _case_delta(case_base[2], case_base[3])
    checks_["interval"] = cmp_base
    per_seed = {}
    for seed in seeds:
        if seed == base_seed:
            c = cmp_base
        else:
            c = compare(crossing(2, seed), crossing(3, seed))
            c["case_delta"] = _case_delta(case(2, seed), case(3, seed))
        per_seed[seed] = c
    checks_["seeds"] = per_seed
    for w in made:
        r = {d: (crossing(d, w=w) if d == w.dim else base[d]) for d in (2, 3)}
        c = compare(r[2], r[3])
        nt = {d: (case(d, w=w) if d == w.dim else case_base[d]) for d in (2, 3)}
        c["case_delta"] = _case_delta(nt[2], nt[3])
        checks_[w.check] = c

    own = {} if not s.own_conclusions else {d: {"interval": per_wake(d),
               "seeds": {sd: per_wake(d, sd) for sd in seeds if sd != base_seed}}
           for d in (2, 3)}
    for d in own:
        own[d]["seeds"][base_seed] = own[d]["interval"]
        for w in made:
            if w.dim == d:
                own[d][w.check] = per_wake(d, w=w)

    columns = checks(fine)
    def trend(dim, value_at, sign, scale=100):
        """The trend column of `dim`: the value on the base wake, then on each finer wake."""
        ws = [w for w in fine if w.dim == dim]
        if not all(w.exists for w in ws):
            return dict(NOT_RUN)
        return trend_cell(sign, [value_at("interval")] + [value_at(w.check) for w in ws],
                          scale)

    rows = []
    for key, claim, sign, mkey, offset, scale, unit in CONCLUSIONS:
        row = {"key": key, "claim": claim, "unit": unit, "cells": {}}
        for check in columns:
            if check == "seeds":
                vals = [_metric(checks_["seeds"][sd], mkey, offset)[0] for sd in seeds]
                row["cells"][check] = seeds_cell(sign, vals, scale)
            elif check.endswith("converging?"):
                row["cells"][check] = trend(int(check[0]), lambda c, k=mkey, o=offset: _metric(
                    checks_[c], k, o)[0], sign, scale)
            elif check not in checks_:
                row["cells"][check] = dict(NOT_RUN)
            else:
                v, ci = _metric(checks_[check], mkey, offset)
                if key == "case_sign":
                    ci = None  # one scenario: no interval
                one = key == "case_sign" and check == "interval"  # no interval to exclude
                row["cells"][check] = cell(sign, v, ci, scale, "one scenario" if one else None)
        rows.append(row)
    other_dim = {w.check: w.dim for w in fine}
    for key, claim, sign, unit in PER_WAKE if own else ():
        for d in (2, 3):
            row = {"key": f"{key}_{d}d", "claim": f"{claim}, {d}D", "unit": unit, "cells": {}}
            for check in columns:
                if check == "seeds":
                    vals = [own[d]["seeds"][sd][key][0] for sd in seeds]
                    row["cells"][check] = seeds_cell(sign, vals)
                elif check.endswith("converging?"):
                    row["cells"][check] = (
                        trend(d, lambda c, d=d, k=key: own[d][c][k][0], sign) if int(check[0]) == d
                        else {"verdict": "not this wake"})
                elif other_dim.get(check, d) != d:
                    row["cells"][check] = {"verdict": "not this wake"}
                elif check not in own[d]:
                    row["cells"][check] = dict(NOT_RUN)
                else:
                    row["cells"][check] = cell(sign, *own[d][check][key])
            rows.append(row)
    if s.reachability:
        rows += reach_rows(study, fine, columns, seeds, base_seed)
    out = {"seeds": seeds, "checks": list(columns),
           "fine_wakes": {w.check: str(w.path) for w in fine},
           "rows": rows,
           # the full 2D-against-3D comparison behind each column (intervals, paired tests)
           "compare": {k: v for k, v in checks_.items() if k != "seeds"}}
    study.summary["robustness"] = out
    study.out.mkdir(parents=True, exist_ok=True)
    (study.out / "robustness.md").write_text(markdown(out) + "\n")


def _num(v) -> str:
    if v is None:
        return "-"
    if not np.isfinite(v):
        return "only 2D reaches" if v > 0 else "only 3D reaches"
    return f"{v:+.1f}" if abs(v) >= 1 else f"{v:+.2f}"


def _cell(c: dict) -> str:
    if c["verdict"] in ("not run", "not this wake", "no controller"):
        return {"not run": "not run", "not this wake": "-",
                "no controller": "- (no controller)"}[c["verdict"]]
    if c.get("trend"):
        return f"{c['verdict']} ({', '.join(_num(v) for v in c['values'])})"
    if "values" in c:
        v = [x for x in c["values"] if x is not None and np.isfinite(x)]
        rng = f"{_num(min(v))} to {_num(max(v))}" if v else "-"
        return f"{c['verdict']} ({rng})"
    ci = c.get("ci")
    return f"{c['verdict']} ({_num(c['value'])}" + (
        f" [{_num(ci[0])}, {_num(ci[1])}]" if ci and ci[0] is not None else "") + ")"


def markdown(out: dict) -> str:
    """The table as markdown: one row per conclusion, one column per check (the seeds'
    column only with two seeds or more), then the conclusions the study left out."""
    cols = [c for c in out["checks"] if c != "seeds" or len(out["seeds"]) > 1]
    head = "| conclusion (its number) | " + " | ".join(
        "95% interval excludes 0" if c == "interval" else
        (f"{len(out['seeds'])} controller seeds" if c == "seeds" else c) for c in cols) + " |"
    lines = [head, "|---" * (len(cols) + 1) + "|"]
    for r in out["rows"]:
        lines.append(f"| {r['claim']} ({r['unit']}) | "
                     + " | ".join(_cell(r["cells"][c]) for c in cols) + " |")

    keys = {r["key"] for r in out["rows"]}
    missing = [c for k, c, *_ in PER_WAKE if f"{k}_2d" not in keys] + [
        c for k, c, *_ in REACH_ROWS if k not in keys]
    if missing:
        lines += ["", "Not in this study: " + "; ".join(missing) + "."]
    return "\n".join(lines)
