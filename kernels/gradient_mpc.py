"""Gradient MPC (the paper's method): projected gradient descent on the same cost and bounds,
gradients by Taichi reverse-mode autodiff, batched over the swarm.

Per control step and swimmer, the control sequence U (horizon x dim, inside the box |u| <= eta)
is improved by `iterations` projected-gradient steps with a per-swimmer step size that grows
on success and halves on failure (a monotone, Armijo-like descent): the reference MPPI is
measured against. The optimum is local, as with the paper's IPOPT.
"""

import taichi as ti

from . import integrate
from .chunked import DeviceLimitError

NO_AUTODIFF = ("gradient MPC needs Taichi's autodiff stack (the 'adstack' extension) for its "
               "rollout loop, which Taichi's {arch} backend does not have (its gradients would "
               "come out zero); run it with --arch cpu or cuda, or use controller.kind = 'mppi'")


def autodiff_supported() -> bool:
    """Whether the backend Taichi runs on differentiates through the rollout loop."""
    from taichi._lib import core

    return bool(core.is_extension_supported(ti.lang.impl.current_cfg().arch,
                                            ti.extension.adstack))


@ti.data_oriented
class GradientMPC:
    """Batched projected-gradient MPC on top of a Swarm (shares its field, state and params)."""

    def __init__(self, swarm, iterations=30, step0=0.5):
        if not autodiff_supported():
            raise DeviceLimitError(NO_AUTODIFF.format(arch=ti.lang.impl.current_cfg().arch.name))
        self.sw = swarm
        self.dim = swarm.dim
        self.n = swarm.n
        self.horizon = swarm.horizon
        self.iterations = int(iterations)
        self.step0 = float(step0)
        vec = lambda shape, g=False: ti.Vector.field(self.dim, ti.f32, shape=shape,  # noqa
                                                     needs_grad=g)
        self.u = vec((self.n, self.horizon), True)
        self.cand = vec((self.n, self.horizon))
        self.cost = ti.field(ti.f32, self.n, needs_grad=True)
        self.cand_cost = ti.field(ti.f32, self.n)
        self.step_size = ti.field(ti.f32, self.n)

    @ti.func
    def rollout(self, i: ti.i32, step: ti.i32, ctrl: ti.template()) -> ti.f32:
        sw = self.sw
        p = sw.position[i]
        goal = sw.target[i]
        t = sw.release_time[i] + step * sw.dt
        q = sw.q_diag[None]
        r = sw.r_diag[None]
        s = 0.0
        alive = 1.0
        for h in range(self.horizon):
            u = ctrl[i, h]
            p_new, flag, t = integrate.model_step(sw.field, p, t, u, sw.dt,
                                                  sw.rollout_method, sw.forecast)
            bad = 0
            if flag != 0 or sw.field.in_body(p_new) != 0:
                bad = 1
            if bad == 1:
                alive = 0.0
            e = sw.field.separation(p_new, goal)
            # after leaving the field the plan is charged the penalty per remaining step
            s += alive * ((q * e * e).sum() + (r * u * u).sum()) * sw.dt \
                + (1.0 - alive) * sw.penalty[None]
            p = p_new
        if ti.static(sw.terminal):  # the time-optimal time to go where the plan ends
            t_end = sw.release_time[i] + (step + self.horizon) * sw.dt
            s += alive * sw.terminal_weight[None] * sw.time_to_go.value(p, t_end)
        return s

    @ti.kernel
    def forward(self, step: ti.i32):
        # no status test around the rollout: an `if` enclosing the loop breaks Taichi's
        # reverse-mode AD stack (gradients of all but the last step vanish); finished
        # swimmers are simply not updated by accept()
        for i in range(self.n):
            self.cost[i] += self.rollout(i, step, self.u)

    @ti.kernel
    def forward_candidate(self, step: ti.i32):
        for i in range(self.n):
            if self.sw.status[i] == 0:
                self.cand_cost[i] = self.rollout(i, step, self.cand)

    @ti.kernel
    def propose(self):
        eta = self.sw.bounds[None]
        for i in range(self.n):
            if self.sw.status[i] == 0:
                # scale the step by the largest gradient so the step size is in control units
                gmax = 1e-12
                for h in range(self.horizon):
                    gmax = ti.max(gmax, (ti.abs(self.u.grad[i, h]) / eta).max())
                a = self.step_size[i] / gmax
                for h in range(self.horizon):
                    v = self.u[i, h] - a * self.u.grad[i, h] * eta * eta
                    self.cand[i, h] = ti.min(ti.max(v, -eta), eta)

    @ti.kernel
    def accept(self):
        for i in range(self.n):
            if self.sw.status[i] == 0:
                if self.cand_cost[i] < self.cost[i]:
                    for h in range(self.horizon):
                        self.u[i, h] = self.cand[i, h]
                    self.step_size[i] = ti.min(self.step_size[i] * 1.5, 2.0)
                else:
                    self.step_size[i] = ti.max(self.step_size[i] * 0.5, 1e-4)

    @ti.kernel
    def reset(self):
        for i, h in self.u:
            self.u[i, h] = ti.Vector([0.0] * self.dim, ti.f32)
        for i in range(self.n):
            self.step_size[i] = self.step0

    @ti.kernel
    def publish_and_shift(self):
        """First control -> swarm.nominal[i, 0] (applied by the swarm); warm-start shift."""
        for i in range(self.n):
            self.sw.nominal[i, 0] = self.u[i, 0]
            for h in range(self.horizon - 1):
                self.u[i, h] = self.u[i, h + 1]
            self.step_size[i] = ti.max(self.step_size[i], 0.05)

    def optimize(self, step: int):
        """Run the projected-gradient iterations for every active swimmer at `step`
        (then publish_and_shift() hands the first control to the swarm)."""
        for _ in range(self.iterations):
            self.cost.fill(0.0)
            self.u.grad.fill(0.0)
            self.forward(step)
            self.cost.grad.fill(1.0)
            self.forward.grad(step)
            self.propose()
            self.forward_candidate(step)
            self.accept()

    @ti.kernel
    def evaluate(self, step: ti.i32):
        """cost[i] <- J(u[i]) (no gradient), for tests and reports."""
        for i in range(self.n):
            self.cost[i] = self.rollout(i, step, self.u)
