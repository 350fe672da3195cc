"""Rerun recordings of navigation runs: every bit of Rerun logging in taichinav lives here.

Two ways in:

* :func:`record_results` turns a finished (or partial) results file and its wake into a
  recording (a ``.rrd`` file or a spawned viewer): ``taichinav view RESULTS``; a
  reachability map's results file becomes a map view (:mod:`.reach`).
* :class:`LiveLogger` logs a run while it goes: ``taichinav run CONFIG --rerun [FILE.rrd]``.

Modules: :mod:`.geometry` (names, timelines, colours, the slice in D), :mod:`.writer` (the
static scene, swimmers, trails, plots), :mod:`.wake` (vorticity frames and Q meshes),
:mod:`.blueprint` (the layouts), :mod:`.record` (``view``), :mod:`.live` (``--rerun``),
:mod:`.reach` (reachability maps).

Timelines, both durations in D/U (the viewer prints them as seconds): ``time_since_release``
(the one a recording opens on: 0 at the first release; swimmers of a later phase appear at
their own release) and ``wake_time`` (the wake file's clock; a swimmer released at wake time
r is at r + t after navigating for t), with the sequence timeline ``plant_step`` beside them
(swimmer.dt steps since the first release, each time rounded to the nearest step). Entity
paths (2D results live in the z = 0 plane):

========================================  =====================================================
``world``                                 3D view space (y up); annotation context: class id
                                          = status, named and coloured (see STATUS_COLORS)
``world/body``                            the cylinder (static)
``world/starts``, ``world/targets``       every drawn scenario's start and target (static)
``world/targets/success_radius``          wire spheres of the success radius (at most
                                          MAX_TARGET_RINGS distinct targets)
``world/swimmers/phase_<k>``              swimmers released at the k-th release time, points
                                          whose class id is the status, labels hidden;
                                          static ``AnyValues`` per point: ``row`` (results
                                          row; ``view`` adds ``release_wake_time``,
                                          ``nav_time``, ``energy``, ``final_status[_name]``).
                                          Live logging names batches after the first
                                          ``phase_<k>_batch<b>``
``world/trajectories/phase_<k>``          one segment per trailing swimmer and saved step;
                                          the blueprint shows the last trail_time D/U
``world/wake/vorticity``                  omega_z on the z-slice, a coloured mesh
``world/wake/q_0_5``, ``q_0_1``           3D: Q-criterion iso-surfaces (Q = 0.5, 0.1),
                                          meshes coloured by omega_z
``slice``                                 the slice view's space: annotation context
``slice/xy``                              a y flip (Rerun's 2D views point y down); below it
                                          everything is in wake coordinates, D
``slice/xy/vorticity``                    omega_z on the slice, an image placed in D by its
                                          Transform3D (pixel -> D)
``slice/xy/position/x``, ``/y``           invisible (opacity 0) images of each pixel's x and
                                          y in D over the omega_z image: hover reports them
``slice/xy/swimmers/phase_<k>``, ...      the swimmers, trails, starts, targets (and their
                                          success-radius rings), body, in D (x, y)
``slice/xy/grid``, ``slice/xy/legend``    coordinate lines every 1 D with tick labels; the
                                          status legend (points labelled by the context)
``plots/status/<status>``                 swimmers in each status over time (navigating,
                                          reached, timed out, ...), in the status colours
``plots/fraction_reached``                fraction of all scenarios that reached by then
``plots/mean_distance``                   mean |x - x_target| of the released swimmers, D
``plots/nav_time``                        per-row N_T (bar chart; 0 where not reached), static
``map/phase_<k>/xy/...``                  reachability maps (:mod:`.reach`)
========================================  =====================================================

Rows still at status 0 (not computed: an interrupted run) are left out.

What a person sees when a recording opens, and what it costs: docs/rerun.md.
"""

from __future__ import annotations

from .blueprint import build_blueprint, reach_blueprint
from .geometry import (
    APPLICATION_ID,
    SLICE,
    SLICE_XY,
    STATUS_COLORS,
    STATUS_LABELS,
    STEP_TIMELINE,
    TIMELINE,
    TIMELINES,
    WAKE_TIMELINE,
    end_index,
    group_name,
    q_entity,
    release_groups,
    selected_rows,
)
from .live import LIVE_OPTIONS, LiveLogger
from .reach import is_reach, log_reach
from .record import LazySnapshots, log_results, record_results
from .writer import RecordingOptions, ViewError, Writer

__all__ = [
    "APPLICATION_ID", "LIVE_OPTIONS", "SLICE", "SLICE_XY", "STATUS_COLORS", "STATUS_LABELS",
    "STEP_TIMELINE", "TIMELINE", "TIMELINES", "WAKE_TIMELINE", "LazySnapshots", "LiveLogger",
    "RecordingOptions", "ViewError", "Writer", "build_blueprint", "end_index", "group_name",
    "is_reach", "log_reach", "log_results", "q_entity", "reach_blueprint", "record_results",
    "release_groups", "selected_rows",
]
