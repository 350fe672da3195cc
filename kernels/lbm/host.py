"""Host methods both LBM steppers share (the two-buffer pull step and the in-place one)."""

import numpy as np


class SolverHost:
    """Relaxation parameters and the body mask of a stepper with fields `params` (1 / tau,
    1 / tau_sponge, inlet speed), `solid2d` (the body's cross-section), `d` and `shape`."""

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
