"""taichinav: MPC navigation of point swimmers in bluff-body wakes, on Taichi."""

__version__ = "0.1.0"
