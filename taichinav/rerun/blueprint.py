"""The layouts a recording opens on (Rerun blueprints built in code).

A 2D run opens on the slice seen from above (swimmers, trails and targets over omega_z, framed
to the navigation region) beside the plots; a 3D run on a 3D view whose camera frames the wake
and its Q-criterion surfaces, with the slice and the plots beside it; a reachability map on its
N_T map per release phase (and the time-optimal limit's classes when there are any).
"""

from __future__ import annotations

import numpy as np

from .geometry import SLICE, SLICE_XY, STEP_TIMELINE, TIMELINE, TIMELINES, group_name

#: the time panel's state: "collapsed" keeps its control row (play, time field, scrubber)
TIME_PANEL = "collapsed"


def slice_bounds(region) -> dict:
    """VisualBounds2D ranges of the slice view (the y flip of SLICE_XY applied)."""
    (x0, x1), (y0, y1) = region
    return {"x_range": [x0, x1], "y_range": [-y1, -y0]}


def camera_3d(region, z_range) -> dict:
    """EyeControls3D arguments: an orbital eye above, in front of and upstream of the
    navigation region, looking at its centre at mid-span, y up."""
    (x0, x1), (y0, y1) = region
    z0, z1 = z_range
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    size = max(x1 - x0, y1 - y0, z1 - z0)
    eye = centre + size * np.array([-0.2, 0.45, 0.8])
    return {"kind": "orbital", "position": eye.tolist(), "look_target": centre.tolist(),
            "eye_up": [0.0, 1.0, 0.0]}


def _history(tail: float, dt: float | None = None):
    """Trails: the last `tail` D/U before the cursor (tail <= 0: everything before it), on
    each timeline (tail / dt plant steps on STEP_TIMELINE)."""
    import rerun.blueprint as rrb

    def start(**back):
        return (rrb.TimeRangeBoundary.cursor_relative(**back) if tail > 0
                else rrb.TimeRangeBoundary.infinite())

    ranges = [(name, start(seconds=-float(tail))) for name in TIMELINES]
    if dt:
        ranges.append((STEP_TIMELINE, start(seq=-int(round(tail / dt)))))
    return rrb.VisibleTimeRanges([rrb.VisibleTimeRange(
        name, start=s, end=rrb.TimeRangeBoundary.cursor_relative()) for name, s in ranges])


def slice_view(groups: list[str], region, tail: float, with_wake: bool = True,
               dt: float | None = None):
    import rerun.blueprint as rrb

    history = _history(tail, dt)
    kw = {"visual_bounds": rrb.VisualBounds2D(**slice_bounds(region))} if region else {}
    return rrb.Spatial2DView(
        origin=SLICE, name="ω_z and swimmers, x-y (D)" if with_wake else "swimmers, x-y (D)",
        overrides={f"{SLICE_XY}/trajectories/{g}": history for g in groups},
        background=(250, 250, 250), **kw)


def plot_views() -> list:
    import rerun.blueprint as rrb

    return [
        rrb.TimeSeriesView(origin="plots/status", name="swimmers by status",
                           plot_legend=rrb.PlotLegend(corner="LeftTop")),
        rrb.TimeSeriesView(origin="plots", contents=["plots/fraction_reached"],
                           name="fraction of all scenarios reached",
                           plot_legend=rrb.PlotLegend(visible=False)),
        rrb.TimeSeriesView(origin="plots", contents=["plots/mean_distance"],
                           name="mean distance to target (D)",
                           plot_legend=rrb.PlotLegend(visible=False)),
        rrb.BarChartView(origin="plots/nav_time", name="N_T of the swimmers that reached (D/U)",
                         plot_legend=rrb.PlotLegend(visible=False)),
    ]


def _panels(layout):
    import rerun.blueprint as rrb

    return rrb.Blueprint(layout, rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=TIMELINE, state=TIME_PANEL),
                         collapse_panels=False)


def build_blueprint(dim: int, groups: int | list[str], with_wake: bool = True, region=None,
                    z_range=None, tail: float = 4.0, dt: float | None = None):
    """The layout of a run's recording.

    groups: the number of release groups, or the names of the swimmer entities. region:
    ((x0, x1), (y0, y1)) D, what the slice view frames (the Writer's region); z_range: the
    span the 3D camera frames. Trail entities show the last `tail` D/U before the cursor
    (on the plant-step timeline too, given the plant step dt).
    """
    import rerun.blueprint as rrb

    if isinstance(groups, int):
        groups = [group_name(k) for k in range(groups)]
    view2d = slice_view(groups, region, tail, with_wake, dt)
    if dim == 2:
        layout = rrb.Horizontal(view2d, rrb.Vertical(*plot_views()), column_shares=[2, 1])
        return _panels(layout)
    history = _history(tail, dt)
    kw = {}
    if region is not None:
        kw["eye_controls"] = rrb.EyeControls3D(**camera_3d(region, z_range or (0.0, 1.0)))
    view3d = rrb.Spatial3DView(origin="world", name="Q-criterion surfaces and swimmers (3D)",
                               overrides={f"world/trajectories/{g}": history for g in groups},
                               background=(250, 250, 250), **kw)
    plots = plot_views()
    side = rrb.Vertical(view2d, rrb.Tabs(*plots[:3]), plots[3], row_shares=[3, 2, 1])
    return _panels(rrb.Horizontal(view3d, side, column_shares=[3, 2]))


def reach_blueprint(phases: list[int], with_classes: bool, region):
    """One tab per release phase: the N_T map and (with a limit file) its classes."""
    import rerun.blueprint as rrb

    bounds = rrb.VisualBounds2D(**slice_bounds(region))
    tabs = []
    for k in phases:
        nt = rrb.Spatial2DView(origin=f"map/{group_name(k)}", name=f"N_T (D/U), phase {k}",
                               contents=["$origin/**", "- $origin/xy/classes/**"],
                               visual_bounds=bounds, background=(250, 250, 250))
        if with_classes:
            cl = rrb.Spatial2DView(origin=f"map/{group_name(k)}",
                                   name=f"MPC against the time-optimal limit, phase {k}",
                                   contents=["$origin/**", "- $origin/xy/nav_time/**",
                                             "- $origin/xy/trajectories/**"],
                                   visual_bounds=bounds, background=(250, 250, 250))
            tabs.append(rrb.Horizontal(nt, cl, name=f"phase {k}"))
        else:
            tabs.append(nt)
    layout = rrb.Tabs(*tabs) if len(tabs) > 1 else tabs[0]
    return _panels(layout)
