"""Lattice-Boltzmann kernels (Taichi), one module per operator.

lattice      D2Q9 / D3Q19 velocity sets as compile-time constants
equilibrium  third-order Hermite equilibrium, moments, population reconstruction (@ti.func)
collision    recursive-regularized (default) and BGK collision (@ti.func)
boundary     Bouzidi interpolated bounce-back and the link/cylinder intersection (@ti.func)
geometry     the cell kinds (fluid, solid, boundary-adjacent, inlet) of a configuration
layers       the outlet sponge and the absorbing layers (@ti.func)
populations  one copy of the populations: one field, or split by direction into buffers
             under a device's limit (Vulkan)
storage      the in-place copy: float32 or FP16S, whole, split, or in lanes of L cells along z
inplace      InPlaceSolver: the AA pattern, one population copy updated in place
inplace_copies  its host copies (populations, velocity, health, checkpoints)
lanes        the AA step of the interior fluid, L cells along z per thread (SIMD on a CPU)
solver       SolverConfig + LBMSolver: fused pull-stream/collide step, velocity inlet,
             extrapolated outlet with sponge and absorbing layers, slip/no-slip/periodic
             lateral boundaries, momentum-exchange force
sample       GridSampler: multilinear resampling onto the output grid
vorticity    vorticity of a lattice velocity field

Nothing here imports taichinav host modules; host orchestration is taichinav.wakegen.
"""
