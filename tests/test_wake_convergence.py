"""The resolution table: observed order and Richardson estimate over unequal refinement
ratios (12 -> 16 -> 20 cells/D), recovered from values with a known order, and the command
on wake files."""

import json

import numpy as np
import pytest

from taichinav.cli.main import main
from taichinav.wake import analytic
from taichinav.wake.convergence import convergence_table, markdown, richardson
from taichinav.wake.file import write_wake

RES = (12, 16, 20)


@pytest.mark.parametrize("order", [1.0, 2.0, 3.5])
def test_a_known_order_and_its_limit_are_recovered(order):
    f0, c = 1.30, 40.0
    h = tuple(1.0 / n for n in RES[::-1])  # finest first
    f = tuple(f0 + c * x ** order for x in h)
    r = richardson(h, f)
    assert r["kind"] == "monotone"
    assert r["order"] == pytest.approx(order, abs=1e-8)
    assert r["extrapolated"] == pytest.approx(f0, abs=1e-9)
    # the GCI bounds the finest value's distance to the limit, with its safety factor
    assert abs(f[0] - f0) / f[0] <= r["gci_fine"] <= 1.25 * abs(f[0] - f0) / f[0] + 1e-12


def test_oscillating_unchanged_and_diverging_values_get_no_order():
    h = (1 / 20, 1 / 16, 1 / 12)
    assert richardson(h, (1.0, 1.1, 1.0))["kind"] == "oscillating"
    assert not richardson(h, (1.0, 1.1, 1.0))["converging"]
    # the mean drag of the 3D wakes: -0.027 from 12 to 16 cells/D, then +0.0008
    damped = richardson((1 / 20, 1 / 16, 1 / 12), (1.341, 1.340, 1.367))
    assert damped == {"kind": "oscillating", "converging": True}
    assert richardson(h, (1.0, 1.0, 1.2))["kind"] == "unchanged"
    # the change from 16 to 20 as large as from 12 to 16: no positive order gives that
    assert richardson(h, (1.2, 1.1, 1.0))["kind"] == "diverging"
    with pytest.raises(ValueError, match="finest grid"):
        richardson((1 / 12, 1 / 16, 1 / 20), (1.0, 1.1, 1.2))


def test_the_table_orders_resolutions_and_treats_the_wavelength_as_discrete():
    vals = {n: {"cd_mean": 1.3 + 30 / n ** 2, "st": 0.2 + (0.01 if n == 16 else 0.0),
                "spanwise_wavelength": 1.0} for n in RES}
    t = convergence_table([(n, vals[n]) for n in (20, 12, 16)])
    assert t["resolutions"] == [12, 16, 20]
    rows = {r["key"]: r for r in t["rows"]}
    assert rows["cd_mean"]["verdict"] == "converging"
    assert rows["cd_mean"]["order"] == pytest.approx(2.0)
    assert rows["st"]["verdict"] == "oscillating" and "order" not in rows["st"]
    assert rows["spanwise_wavelength"]["verdict"] == "unchanged"
    assert "cl_rms" not in rows  # none of the wakes says it
    assert rows["cd_mean"]["changes"] == pytest.approx(
        [vals[16]["cd_mean"] - vals[12]["cd_mean"], vals[20]["cd_mean"] - vals[16]["cd_mean"]])
    two = convergence_table([(12, vals[12]), (20, vals[20])])
    assert {r["verdict"] for r in two["rows"]} == {"two resolutions: no order", "unchanged"}
    with pytest.raises(ValueError, match="same resolution"):
        convergence_table([(12, vals[12]), (12, vals[16])])
    text = markdown(t)
    assert "| mean Cd |" in text and "12 cells/D | 16 cells/D | 20 cells/D" in text


def _wake_at(path, n, cd_mean):
    """A small wake file that says it was made at n cells/D, its drag history oscillating
    about cd_mean over whole periods (what `wake info` reads is the history's mean)."""
    w = analytic.karman(extent=((-2.0, 4.0), (-2.0, 2.0)), spacing=0.25)
    t = np.arange(0.0, 20.0, 0.05)
    w.diagnostics = {"time": t, "cd": cd_mean + 0.05 * np.cos(2 * np.pi * 0.4 * t),
                     "cl": 0.6 * np.sin(2 * np.pi * 0.2 * t)}
    w.attrs["resolution"] = n
    write_wake(path, w)
    return path


def test_the_command_reads_the_wakes_and_refuses_one_without_a_resolution(tmp_path, capsys):
    files = [_wake_at(tmp_path / f"w{n}.h5", n, 1.30 + 30.0 / n ** 2) for n in RES]
    out = tmp_path / "conv.json"
    assert main(["wake", "convergence", *map(str, files[::-1]), "--json", str(out)]) == 0
    table = json.loads(out.read_text())
    rows = {r["key"]: r for r in table["rows"]}
    assert table["files"] == list(map(str, files))
    assert rows["cd_mean"]["order"] == pytest.approx(2.0, abs=1e-3)
    assert rows["cd_mean"]["extrapolated"] == pytest.approx(1.30, abs=1e-4)
    assert rows["st"]["verdict"] == "converged"  # the same lift history in all three
    assert "| mean Cd |" in capsys.readouterr().out
    bare = tmp_path / "bare.h5"
    write_wake(bare, analytic.karman(extent=((-2.0, 4.0), (-2.0, 2.0)), spacing=0.25))
    assert main(["wake", "convergence", str(files[0]), str(bare)]) != 0
    assert "does not say its resolution" in capsys.readouterr().err


def test_wake_info_warns_of_a_record_that_was_still_changing(tmp_path, capsys):
    settled = _wake_at(tmp_path / "settled.h5", 12, 1.36)
    assert main(["wake", "info", str(settled)]) == 0
    assert "warning" not in capsys.readouterr().out
    w = analytic.karman(extent=((-2.0, 4.0), (-2.0, 2.0)), spacing=0.25)
    t = np.arange(0.0, 20.0, 0.05)
    w.diagnostics = {"time": t, "cd": 1.42 - 0.004 * t, "cl": 0.6 * np.sin(2 * np.pi * 0.2 * t)}
    write_wake(tmp_path / "drifting.h5", w)
    assert main(["wake", "info", str(tmp_path / "drifting.h5")]) == 0
    out = capsys.readouterr().out
    assert "warning: the record's halves differ in mean Cd by 2.9% (1.400 and 1.360)" in out
