"""Boundary operators, per link (``@ti.func``).

* :func:`circle_link_fraction` - where a lattice link crosses a circular cylinder (axis along
  z), as a fraction q in [0, 1] of the link, measured from the fluid node.
* :func:`bouzidi` - linear interpolated bounce-back (Bouzidi, Firdaouss & Lallemand 2001) on
  a resting wall, second order in space.
"""


import taichi as ti


@ti.func
def circle_link_fraction(px, py, dx, dy, radius):
    """Fraction q of the link from (px, py) along (dx, dy) where it meets the circle of the given
    radius centred at the origin (lattice units); q is clamped to [1e-4, 1]."""
    a = dx * dx + dy * dy
    b = 2.0 * (px * dx + py * dy)
    c = px * px + py * py - radius * radius
    disc = ti.max(b * b - 4.0 * a * c, 0.0)
    q = (-b - ti.sqrt(disc)) / (2.0 * a)
    return ti.min(ti.max(q, 1e-4), 1.0)


@ti.func
def bouzidi(q, f_out_here, f_out_next, f_in_here, has_next):
    """Population that re-enters the fluid node after a wall at link fraction q.

    f_out_here : post-collision population at the fluid node heading into the wall.
    f_out_next : the same direction at the next fluid node away from the wall.
    f_in_here  : post-collision population at the fluid node heading away from the wall.
    has_next   : 0 if the next node is not fluid (falls back to plain bounce-back for q < 1/2).
    """
    val = f_out_here
    if q < 0.5:
        if has_next != 0:
            val = 2.0 * q * f_out_here + (1.0 - 2.0 * q) * f_out_next
    else:
        val = (f_out_here + (2.0 * q - 1.0) * f_in_here) / (2.0 * q)
    return val
