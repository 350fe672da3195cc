"""Lattice-Boltzmann kernels."""
