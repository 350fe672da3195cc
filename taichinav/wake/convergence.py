"""How a wake's statistics converge with the lattice's resolution.

A table over three or more resolutions of one wake (St, mean Cd, Cl rms, the spanwise
wavelength, the mode-A and mode-B shares): each quantity's values, its changes from one
resolution to the next, and where the three finest change monotonically, the observed order
of convergence and a Richardson estimate of the resolved value, by the procedure of Celik et
al. (J. Fluids Eng. 130, 078001, 2008) for refinement ratios that differ (12 -> 16 -> 20
cells/D: 1.33 then 1.25), with its grid convergence index on the finest wake (GCI, a 1.25
safety factor).

Typical use::

    table = resolution_table(["cylinder3d_re300.h5", "cylinder3d_re300_n16.h5",
                              "cylinder3d_re300_n20.h5"])     # reads what wake info prints
    print(markdown(table))
"""

from __future__ import annotations

import math
from pathlib import Path

# (key of wake_diagnostics, label, discrete): a discrete quantity takes only the values the
# span resolves (4, 2, 1.33, 1, 0.8 D), so it has no order, only whether it changes
QUANTITIES = (
    ("st", "St", False),
    ("cd_mean", "mean Cd", False),
    ("cl_rms", "Cl rms", False),
    ("spanwise_wavelength", "spanwise wavelength (D)", True),
    ("mode_a_power", "mode-A share", False),
    ("mode_b_power", "mode-B share", False),
)


def richardson(h: tuple, f: tuple, iterations: int = 100) -> dict:
    """Observed order and Richardson estimate from three grids.

    h : spacings (h1, h2, h3), finest first (for cells/D n: 1 / n); f : the values there.
    Returns {"kind": "monotone", "order": p, "extrapolated": f_exact, "gci_fine": relative
    GCI on the finest grid}, or {"kind": k} with k "oscillating" (the two changes differ in
    sign; "converging": True where the finer one is the smaller), "diverging" (the finer
    change is not as much smaller as any positive order makes it) or "unchanged" (the two
    finest agree exactly).
    """
    h1, h2, h3 = (float(x) for x in h)
    f1, f2, f3 = (float(x) for x in f)
    if not h1 < h2 < h3:
        raise ValueError(f"spacings must grow from the finest grid: got {h}")
    e21, e32 = f2 - f1, f3 - f2
    if e21 == 0:
        return {"kind": "unchanged"}
    if e32 == 0 or (e32 > 0) != (e21 > 0):
        # Celik's oscillatory convergence: the finer change the smaller; no order, and the
        # finest value is uncertain by about its last change
        return {"kind": "oscillating", "converging": abs(e21) < abs(e32)}
    r21, r32 = h2 / h1, h3 / h2
    ratio = e32 / e21  # > 0: monotone
    # the order solves ratio = r21^p (r32^p - 1) / (r21^p - 1), by Celik's fixed point
    p = math.log(ratio) / math.log(r21)
    for _ in range(iterations):
        if p <= 0:
            return {"kind": "diverging"}
        q = math.log((r21 ** p - 1.0) / (r32 ** p - 1.0))
        p_new = (math.log(ratio) + q) / math.log(r21)
        if abs(p_new - p) < 1e-12:
            p = p_new
            break
        p = p_new
    if not p > 0:
        return {"kind": "diverging"}
    g = r21 ** p
    extrapolated = (g * f1 - f2) / (g - 1.0)
    gci = 1.25 * abs((f1 - f2) / f1) / (g - 1.0) if f1 != 0 else math.inf
    return {"kind": "monotone", "order": p, "extrapolated": extrapolated, "gci_fine": gci}


def convergence_table(entries) -> dict:
    """The table from (cells/D, {quantity: value}) pairs, one per resolution (any order;
    two are enough for the changes, three for an order)."""
    entries = sorted(((int(n), dict(v)) for n, v in entries), key=lambda e: e[0])
    res = [n for n, _ in entries]
    if len(res) < 2:
        raise ValueError("a convergence table needs wakes at two resolutions or more")
    if len(set(res)) != len(res):
        raise ValueError(f"two wakes have the same resolution ({res} cells/D)")
    rows = []
    for key, label, discrete in QUANTITIES:
        vals = [v.get(key) for _, v in entries]
        if any(x is None for x in vals):
            continue
        vals = [float(x) for x in vals]
        row = {"key": key, "label": label, "values": vals,
               "changes": [b - a for a, b in zip(vals, vals[1:])]}
        if discrete:
            row["verdict"] = "unchanged" if len(set(vals)) == 1 else "changes"
        elif len(vals) >= 3:
            r = richardson(tuple(1.0 / n for n in res[-1:-4:-1]), tuple(vals[-1:-4:-1]))
            row.update(r)
            row["verdict"] = {"monotone": "converging", "unchanged": "converged",
                              "diverging": "not converging"}.get(r["kind"], r["kind"])
            if r.get("converging"):
                row["verdict"] = "converging, oscillating"
        else:
            row["verdict"] = "two resolutions: no order"
        rows.append(row)
    return {"resolutions": res, "rows": rows}


def wake_resolution(path) -> int:
    """The lattice resolution (cells/D) that made a generated wake file."""
    import h5py

    with h5py.File(path, "r") as f:
        if "resolution" not in f.attrs:
            raise ValueError(f"{path} does not say its resolution (only wakes made by "
                             "`taichinav wake generate` do)")
        return int(f.attrs["resolution"])


def resolution_table(paths) -> dict:
    """:func:`convergence_table` of generated wake files: the statistics that `wake info`
    prints (taichinav.wake.diagnostics.file_diagnostics), at each file's resolution."""
    from .diagnostics import file_diagnostics

    paths = [Path(p) for p in paths]
    for p in paths:
        if not p.exists():
            raise ValueError(f"no wake file {p}")
    table = convergence_table([(wake_resolution(p), file_diagnostics(p)) for p in paths])
    by_res = {wake_resolution(p): str(p) for p in paths}
    table["files"] = [by_res[n] for n in table["resolutions"]]
    return table


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def markdown(table: dict) -> str:
    """The table as markdown: a row per quantity, its value at each resolution, the changes,
    the observed order and the Richardson estimate where they exist."""
    res = table["resolutions"]
    head = ("| quantity | " + " | ".join(f"{n} cells/D" for n in res)
            + " | changes | observed order | Richardson estimate (GCI) | verdict |")
    lines = [head, "|---" * (len(res) + 5) + "|"]
    for r in table["rows"]:
        order = f"{r['order']:.2f}" if "order" in r else "-"
        est = (f"{_fmt(r['extrapolated'])} ({100 * r['gci_fine']:.1f}%)"
               if "extrapolated" in r else "-")
        changes = ", ".join(f"{c:+.3g}" for c in r["changes"])
        lines.append(f"| {r['label']} | " + " | ".join(_fmt(v) for v in r["values"])
                     + f" | {changes} | {order} | {est} | {r['verdict']} |")
    return "\n".join(lines)
