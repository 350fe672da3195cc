"""Taichi kernels of taichinav (installed as taichinav.kernels)."""
