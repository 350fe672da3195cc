"""Figures carry the findings' uncertainty: error bars span the 95% intervals they are given."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.container import ErrorbarContainer  # noqa: E402

from taichinav.plots import figures as plots  # noqa: E402


def _bar_extents(ax):
    """(low, high) of every vertical error bar drawn on ax, in data units."""
    out = []
    for c in ax.containers:
        if isinstance(c, ErrorbarContainer):
            for seg in c.lines[2][0].get_segments():
                out.append((seg[0][1], seg[1][1]))
    return out


def test_sweep_error_bars_span_the_intervals(tmp_path, monkeypatch):
    captured = {}
    real_save = plots._save

    def keep(fig, path):
        captured["fig"] = fig
        return real_save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    x = np.array([0.05, 0.1, 0.2])
    succ = [0.1, 0.5, 0.6]
    med = [30.0, 20.0, 18.0]
    ci = {"success_ci": [[0.02, 0.2], [0.4, 0.62], None],
          "median_nt_ci": [[25.0, 34.0], [17.0, 23.5], [16.0, 19.0]]}
    path = plots.sweep(None, {"2D": (x, succ, med, ci)}, tmp_path / "s.png", "T_H / T_p")
    assert path.exists()
    a1, a2 = captured["fig"].axes[:2]
    spans = sorted(_bar_extents(a1))
    # the point without an interval gets a bar of zero length at its value
    assert np.allclose(spans, sorted([(0.02, 0.2), (0.4, 0.62), (0.6, 0.6)]))
    assert np.allclose(sorted(_bar_extents(a2)), sorted([(25, 34), (17, 23.5), (16, 19)]))


def test_bounds_map_cells_state_their_interval(tmp_path, monkeypatch):
    captured = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: captured.setdefault("fig", fig))
    succ = np.array([[0.5, 0.6]])
    med = np.array([[20.0, np.nan]])
    plots.bounds_map([0.9], [0.2, 0.5], succ, med, tmp_path / "b.png",
                     success_ci=[[[0.41, 0.59], [0.5, 0.7]]], median_ci=[[[18.0, 22.5], None]])
    texts = [t.get_text() for ax in captured["fig"].axes for t in ax.texts]
    assert "0.50\n[0.41, 0.59]" in texts and "20.00\n[18.00, 22.50]" in texts
    assert "nan" in texts  # no interval where there is no median


def test_fig1b_legend_gives_the_intervals(tmp_path, monkeypatch):
    from types import SimpleNamespace

    captured = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: captured.setdefault("fig", fig))
    nt = np.array([10.0, 12.0, np.inf, 20.0])
    res = {2: SimpleNamespace(nav_time=nt)}
    plots.nav_time_distribution(res, tmp_path / "f.png", intervals={
        2: {"success_ci": [0.5, 0.95], "nav_time_median_ci": [10.0, 20.0]}})
    label = captured["fig"].axes[0].get_legend().get_texts()[0].get_text()
    assert label == "2D: 75% [50, 95] reached, median N_T 12.0 [10.0, 20.0]"
