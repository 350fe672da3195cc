# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     name: python3
# ---

# %% [markdown]
# # Your own flow in twenty lines
#
# A meandering jet built with xarray, a taichinav Wake from it, 10,000 MPPI swimmers across
# it, their results as an xarray Dataset, one figure, and the time-optimal limit beside
# them. Lengths in D, velocities in U, times in D/U. Runs on a CPU in well under a minute
# (`jupytext --to notebook own_flow.py` makes it a notebook; the test suite runs it as a
# script).

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import taichinav as tn  # noqa: E402

# %% [markdown]
# A jet along x whose centre line meanders, travelling at speed c: stream function
# psi = -L tanh((y - B cos(k (x - c t))) / L), velocity (u, v) = (d psi/dy, -d psi/dx).
# It repeats every 2 pi / (k c) D/U, which the Wake is told.

# %%
k, c, B, L = np.pi / 4, 0.5, 0.6, 0.5
period = 2 * np.pi / (k * c)
x = xr.DataArray(np.linspace(0, 8, 81), dims="x")
y = xr.DataArray(np.linspace(-2, 2, 41), dims="y")
t = xr.DataArray(np.linspace(0, period, 33)[:-1], dims="t")
psi = -L * np.tanh((y - B * np.cos(k * (x - c * t))) / L)
flow = xr.Dataset({"u": psi.differentiate("y"), "v": -psi.differentiate("x")},
                  coords={"x": x, "y": y, "t": t})
wake = tn.Wake.from_xarray(flow, time_periodic=True, period=period)
print(wake.dim, wake.velocity.shape, wake.spacing)

# %% [markdown]
# 2,000 start/target pairs crossing the jet, each released at 5 phases of its period:
# 10,000 swimmers, steered by MPPI (16 samples, a horizon of 5 steps of 0.05 D/U, swimming
# at up to 0.9 U on each axis, at the same cost on each), 5 D/U to arrive within D/3.

# %%
exp = tn.Experiment(name="own_flow").replace(
    swimmer={"max_time": 5.0},
    controller={"samples": 16, "horizon": 5, "bounds": [0.9, 0.9, 0.5], "r": [0.1, 0.1, 0.1]},
    scenarios={"kind": "wake_crossing", "count": 2000, "phases": 5, "x_range": [1.0, 6.0],
               "start_y": [-1.2, -0.3], "target_y": [0.3, 1.2]},
    run={"batch_size": 10000},
)
res = tn.run(exp, wake, out="own_flow.h5", resume=True, progress=False)
print(res.summary())

# %% [markdown]
# The results as an xarray Dataset: one row per swimmer, trajectories over `time`.

# %%
ds = res.to_xarray()
reached = ds.where(ds.status == 1, drop=True)
print(ds.sizes, f"median N_T {float(reached.nav_time.median()):.2f} D/U")

# %% [markdown]
# The time-optimal limit from the first swimmer's start at its release: the earliest arrival
# T* at every target node (no controller can beat it), against what MPC took.

# %%
first = ds.isel(swimmer=0)
lim = tn.solve_limit(wake, start=first.start.values, release=float(first.release_time),
                     bounds=(0.9, 0.9), max_time=5.0)
print(f"swimmer 0: T* to its target {lim.at(first.target.values)[0]:.2f} D/U, MPC "
      f"{float(first.nav_time):.2f} D/U; T* within 5 D/U at "
      f"{100 * lim.reachable().mean():.0f}% of the nodes")

# %%
fig, ax = plt.subplots(figsize=(8, 4))
flow.u.isel(t=0).plot.pcolormesh(x="x", y="y", ax=ax, cmap="RdBu_r", add_colorbar=False)
lim.to_xarray().t_star.plot.contour(x="x", y="y", ax=ax, levels=[1, 2, 3], colors="k")
for s in range(0, 2000, 100):  # 20 pairs at their first phase
    tr = ds.trajectory.isel(swimmer=s)
    ax.plot(tr.sel(axis="x"), tr.sel(axis="y"), lw=0.8,
            color="g" if int(ds.status[s]) == 1 else "0.4")
ax.set_aspect("equal")
ax.plot(*first.start.values, "k*")
ax.set_title("20 of 10,000 swimmers (green: reached), T* from swimmer 0 (contours, D/U)")
fig.savefig("own_flow.png", dpi=80, bbox_inches="tight")
