"""Vorticity of a lattice velocity field by second-order central differences."""

import taichi as ti


@ti.kernel
def vorticity_2d(vel: ti.template(), omega: ti.template(), h: ti.f32):
    """omega_z = dv/dx - du/dy on the interior; one-sided rows are left at zero. h: cell size."""
    nx, ny = vel.shape
    for i, j in omega:
        w = 0.0
        if 0 < i < nx - 1 and 0 < j < ny - 1:
            w = ((vel[i + 1, j][1] - vel[i - 1, j][1])
                 - (vel[i, j + 1][0] - vel[i, j - 1][0])) / (2.0 * h)
        omega[i, j] = w


@ti.kernel
def vorticity_3d(vel: ti.template(), omega: ti.template(), h: ti.f32):
    """omega = curl u (3 components); x, y interior only, z periodic. h: cell size."""
    nx, ny, nz = vel.shape
    for i, j, k in omega:
        w = ti.Vector([0.0, 0.0, 0.0])
        if 0 < i < nx - 1 and 0 < j < ny - 1:
            kp = (k + 1) % nz
            km = (k + nz - 1) % nz
            dudy = vel[i, j + 1, k] - vel[i, j - 1, k]
            dudz = vel[i, j, kp] - vel[i, j, km]
            dudx = vel[i + 1, j, k] - vel[i - 1, j, k]
            w = ti.Vector([dudy[2] - dudz[1], dudz[0] - dudx[2], dudx[1] - dudy[0]]) / (2.0 * h)
        omega[i, j, k] = w
