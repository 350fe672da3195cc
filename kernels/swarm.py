"""Swarm state (structure of arrays) and the per-control-step kernel.

One launch of :meth:`Swarm.control_step` advances every active swimmer by one plant step:
MPPI rollouts for all (swimmer, sample) pairs in parallel, then per swimmer the weighted
update, the plant step with the first control, the status update and the warm-start shift.
"""

import taichi as ti

from . import integrate, mppi

ACTIVE = 0
REACHED = 1
TIMED_OUT = 2
LEFT_FIELD = 3
HIT_BODY = 4
UNUSED = 255  # padding rows of a partial batch

CONTROLLER_NONE = 0  # passive drifters
CONTROLLER_MPPI = 1
CONTROLLER_EXTERNAL = 2  # nominal sequence supplied by another optimiser (gradient MPC)
CONTROLLER_TIME_OPTIMAL = 3  # bang-bang feedback down the time to go: u_i = -eta_i sgn(d_i W)


@ti.data_oriented
class Swarm:
    """Device state of n swimmers navigating one GridField.

    Compile-time: dim, n, horizon, samples, dt, integrators, controller, the planner's flow
    model (forecast), trajectory cadence.
    Runtime (fields, set by :meth:`set_params`): Q and R diagonals, bounds eta, noise std,
    temperature, success radius, rollout penalty.

    Fields (shapes)
    ---------------
    position, target : (n,) dim-vectors, D
    release_time : (n,) D/U, wake time at which the swimmer starts
    scenario_id : (n,) global scenario index (keys the random numbers)
    status : (n,) i32, ACTIVE / REACHED / TIMED_OUT / LEFT_FIELD / HIT_BODY / UNUSED
    nav_time, energy, path_length : (n,) D/U, U^2 D/U (integral |u|^2 dt), D
    end_step : (n,) i32, plant steps taken when the swimmer stopped (any status)
    nominal : (n, horizon) dim-vectors, unclipped nominal control sequence
    trajectory, control : (n, n_saved) dim-vectors, every save_every steps (NaN after the end)
    """

    def __init__(self, field, n, horizon=10, samples=256, dt=0.05, integrator="rk4",
                 rollout_integrator="rk4", controller=CONTROLLER_MPPI, save_every=10,
                 n_saved=2, forecast="exact", time_to_go=None, terminal=False):
        self.field = field
        # the time-optimal time to go to the batch's target (kernels.timetogo.TimeToGo): the
        # time-optimal controller descends it, MPPI adds it at the end of each rollout
        self.time_to_go = time_to_go
        self.terminal = bool(terminal)
        assert time_to_go is not None or not (terminal or controller == CONTROLLER_TIME_OPTIMAL)
        self.dim = field.dim
        self.n = int(n)
        self.horizon = int(horizon)
        self.samples = int(samples)
        self.dt = float(dt)
        self.plant_method = integrate.NAMES[integrator]
        self.rollout_method = integrate.NAMES[rollout_integrator]
        self.controller = int(controller)
        self.forecast = integrate.FORECASTS[forecast]  # the planner's model of the flow
        self.save_every = int(save_every)
        self.n_saved = int(n_saved)
        d = self.dim
        vec = lambda shape: ti.Vector.field(d, ti.f32, shape=shape)  # noqa: E731
        self.position = vec(self.n)
        self.target = vec(self.n)
        self.release_time = ti.field(ti.f32, self.n)
        self.scenario_id = ti.field(ti.i32, self.n)
        self.status = ti.field(ti.i32, self.n)
        self.nav_time = ti.field(ti.f32, self.n)
        self.energy = ti.field(ti.f32, self.n)
        self.path_length = ti.field(ti.f32, self.n)
        self.end_step = ti.field(ti.i32, self.n)
        self.applied = vec(self.n)
        self.nominal = vec((self.n, self.horizon))
        self.accum = vec((self.n, self.horizon))
        self.costs = ti.field(ti.f32, (self.n, max(self.samples, 1)))
        self.trajectory = vec((self.n, self.n_saved))
        self.control = vec((self.n, self.n_saved))
        self.q_diag = ti.Vector.field(d, ti.f32, shape=())
        self.r_diag = ti.Vector.field(d, ti.f32, shape=())
        self.bounds = ti.Vector.field(d, ti.f32, shape=())
        self.noise_std = ti.Vector.field(d, ti.f32, shape=())
        self.temperature = ti.field(ti.f32, shape=())
        self.noise_correlation = ti.field(ti.f32, shape=())
        self.radius = ti.field(ti.f32, shape=())
        self.penalty = ti.field(ti.f32, shape=())
        self.terminal_weight = ti.field(ti.f32, shape=())

    # ---- setup --------------------------------------------------------------------------
    def set_params(self, q_diag, r_diag, bounds, noise_std, temperature, radius, penalty,
                   noise_correlation=0.0, terminal_weight=0.0):
        self.terminal_weight[None] = float(terminal_weight)
        self.q_diag[None] = list(q_diag)
        self.r_diag[None] = list(r_diag)
        self.bounds[None] = list(bounds)
        self.noise_std[None] = list(noise_std)
        self.temperature[None] = float(temperature)
        self.radius[None] = float(radius)
        self.penalty[None] = float(penalty)
        self.noise_correlation[None] = float(noise_correlation)

    @ti.kernel
    def reset(self, start: ti.types.ndarray(), target: ti.types.ndarray(),
              release: ti.types.ndarray(), ids: ti.types.ndarray(), count: ti.i32):
        """Load rows [0, count) from (count, dim) start/target, (count,) release/ids; pad."""
        nan = ti.cast(0.0, ti.f32) / ti.cast(0.0, ti.f32)
        for i in range(self.n):
            zero = ti.Vector([0.0] * self.dim, ti.f32)
            if i < count:
                p = ti.Vector([0.0] * self.dim, ti.f32)
                g = ti.Vector([0.0] * self.dim, ti.f32)
                for d in ti.static(range(self.dim)):
                    p[d] = start[i, d]
                    g[d] = target[i, d]
                self.position[i] = self.field.wrap(p)
                self.target[i] = g
                self.release_time[i] = release[i]
                self.scenario_id[i] = ids[i]
                self.status[i] = ACTIVE
            else:
                self.position[i] = zero
                self.target[i] = zero
                self.release_time[i] = 0.0
                self.scenario_id[i] = -1
                self.status[i] = UNUSED
            self.nav_time[i] = ti.math.inf
            self.energy[i] = 0.0
            self.path_length[i] = 0.0
            self.end_step[i] = 0
            self.applied[i] = zero
            for h in range(self.horizon):
                self.nominal[i, h] = zero
            for s in range(self.n_saved):
                self.trajectory[i, s] = ti.Vector([nan] * self.dim, ti.f32)
                self.control[i, s] = ti.Vector([nan] * self.dim, ti.f32)
            self.trajectory[i, 0] = self.position[i]

    @ti.kernel
    def check_start(self):
        """Swimmers that start outside the field or in the body end before step 0."""
        for i in range(self.n):
            if self.status[i] == ACTIVE:
                t = self.release_time[i]
                v, flag = self.field.sample(self.position[i], t)
                if flag != 0:
                    self.status[i] = LEFT_FIELD
                elif self.field.in_body(self.position[i]) != 0:
                    self.status[i] = HIT_BODY
                elif (self.field.separation(self.position[i], self.target[i]).norm()
                      <= self.radius[None]):
                    self.status[i] = REACHED
                    self.nav_time[i] = 0.0

    # ---- the control step --------------------------------------------------------------
    @ti.kernel
    def control_step(self, step: ti.i32, max_steps: ti.i32, seed: ti.u32):
        """Advance every ACTIVE swimmer from step to step + 1 (one launch for the swarm)."""
        if ti.static(self.controller == CONTROLLER_MPPI):
            for i, k in ti.ndrange(self.n, self.samples):
                if self.status[i] == ACTIVE:
                    self.costs[i, k] = mppi.rollout_cost(self, i, k, step, seed)
        for i in range(self.n):
            if self.status[i] == ACTIVE:
                u = ti.Vector([0.0] * self.dim, ti.f32)
                if ti.static(self.controller == CONTROLLER_MPPI):
                    mppi.update_nominal(self, i, step, seed)
                if ti.static(self.controller == CONTROLLER_TIME_OPTIMAL):
                    u = self.time_optimal_control(i, step)
                elif ti.static(self.controller != CONTROLLER_NONE):
                    u = mppi.clip(self.nominal[i, 0], self.bounds[None])
                self.advance(i, u, step, max_steps)
                if ti.static(self.controller == CONTROLLER_MPPI):
                    mppi.shift_nominal(self, i)

    @ti.kernel
    def drift(self, step: ti.i32, n_steps: ti.i32, max_steps: ti.i32):
        """Passive drifters (u = 0): advance every ACTIVE swimmer n_steps plant steps from
        `step` in one launch (no per-step launch overhead; each thread keeps its swimmer)."""
        zero = ti.Vector([0.0] * self.dim, ti.f32)
        for i in range(self.n):
            if self.status[i] == ACTIVE:
                for s in range(n_steps):
                    self.advance(i, zero, step + s, max_steps)
                    if self.status[i] != ACTIVE:
                        break

    @ti.func
    def time_optimal_control(self, i: ti.i32, step: ti.i32):
        """The bang-bang optimum u_i = -eta_i sgn(d_i tau) at the swimmer; where the target is
        out of reach in the time allowed (tau at its cap: no gradient) head straight for it."""
        p = self.position[i]
        s = self.release_time[i] + step * self.dt
        eta = self.bounds[None]
        g = -self.field.separation(self.target[i], p)  # d|e|/dx direction: the fallback
        if self.time_to_go.value(p, s) < self.time_to_go.cap[None] - 1e-3:
            g = self.time_to_go.gradient(p, s)
        u = ti.Vector([0.0] * self.dim, ti.f32)
        for d in ti.static(range(self.dim)):
            if g[d] > 0.0:
                u[d] = -eta[d]
            elif g[d] < 0.0:
                u[d] = eta[d]
        return u

    @ti.func
    def advance(self, i: ti.i32, u, step: ti.i32, max_steps: ti.i32):
        """Plant step of swimmer i with control u held over dt; statuses; bookkeeping."""
        p0 = self.position[i]
        t = self.release_time[i] + step * self.dt
        p1, flag = integrate.step(self.field, p0, t, u, self.dt, self.plant_method)
        self.applied[i] = u
        if flag != 0:
            self.status[i] = LEFT_FIELD  # keep the last position inside the field
        else:
            self.position[i] = p1
            if ti.static(self.controller != CONTROLLER_NONE):  # drifters spend nothing
                self.energy[i] += u.dot(u) * self.dt
            self.path_length[i] += self.field.separation(p1, p0).norm()
            e = self.field.separation(p1, self.target[i])
            if self.field.in_body(p1) != 0:
                self.status[i] = HIT_BODY
            elif e.dot(e) <= self.radius[None] * self.radius[None]:
                self.status[i] = REACHED
                self.nav_time[i] = (step + 1) * self.dt
            elif step + 1 >= max_steps:
                self.status[i] = TIMED_OUT
        nxt = step + 1
        if self.status[i] != ACTIVE:
            self.end_step[i] = nxt
        # save on the cadence, and the final position of a swimmer that just ended (in the
        # next slot, so every line ends where the swimmer stopped)
        if nxt % self.save_every == 0 or self.status[i] != ACTIVE:
            slot = (nxt + self.save_every - 1) // self.save_every
            if slot < self.n_saved:
                self.trajectory[i, slot] = self.position[i]
                self.control[i, slot] = u

    @ti.kernel
    def count_active(self) -> ti.i32:
        c = 0
        for i in range(self.n):
            if self.status[i] == ACTIVE:
                c += 1
        return c

    @ti.kernel
    def timeout_rest(self):
        for i in range(self.n):
            if self.status[i] == ACTIVE:
                self.status[i] = TIMED_OUT
