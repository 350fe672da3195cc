"""Methods both LBM steppers share (the two-buffer pull step and the in-place one): their
relaxation parameters, the body mask and a cell's velocity."""

import numpy as np
import taichi as ti


@ti.data_oriented
class SolverHost:
    """Relaxation parameters, the body mask and a cell's velocity of a stepper with fields
    `params` (1 / tau, 1 / tau_sponge, inlet speed), `solid2d` (the body's cross-section),
    `d`, `shape`, `cfg`, `_has_force` and its `_moments`."""

    @ti.func
    def _velocity(self, f):
        """The velocity of a cell with populations f: the first moment, and with a body
        force half of it (Guo's forcing: the velocity the force acts on)."""
        rho, u, _ = self._moments(f)
        if ti.static(self._has_force):
            g = ti.Vector(ti.static(list(self.cfg.body_force)), dt=ti.f32)
            u += 0.5 * g / rho
        return u

    def set_params(self, tau: float, u_inlet: float, tau_sponge: float | None = None) -> None:
        if not tau > 0.5:
            raise ValueError(f"relaxation time tau must exceed 0.5, got {tau}")
        ts = max(tau, 1.0) if tau_sponge is None else tau_sponge
        self.tau, self.u_inlet, self.tau_sponge = float(tau), float(u_inlet), float(ts)
        self.params.from_numpy(np.array([1.0 / tau, 1.0 / ts, u_inlet], dtype=np.float32))

    def solid_mask(self) -> np.ndarray:
        """(nx, ny[, nz]) uint8, 1 inside the body."""
        if self.d == 3:
            return np.repeat(self.solid2d[:, :, None], self.shape[2], axis=2)
        return self.solid2d.copy()
