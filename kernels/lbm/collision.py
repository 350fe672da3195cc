"""Collision operators, per cell (``@ti.func``).

* ``rr``  recursive regularized (Malaspinas 2015; Coreixas et al. 2017): the non-equilibrium
  part is projected on the second-order Hermite moment and its third-order moments are rebuilt
  recursively, a3neq_aab = u_b a2neq_aa + 2 u_a a2neq_ab. Stable at tau close to 0.5.
* ``bgk``  single relaxation time, kept as the reference and for benchmarks.

Each returns post-collision populations; omega = 1 / tau.
"""


import enum

import taichi as ti

from .equilibrium import (
    make_equilibrium,
    make_moments,
    make_moments_pairs,
    make_reconstruct,
    make_reconstruct_pairs,
)
from .lattice import CS2, Lattice


class Collision(enum.Enum):
    RR = "rr"
    BGK = "bgk"

    @classmethod
    def parse(cls, name) -> "Collision":
        if isinstance(name, Collision):
            return name
        try:
            return cls(str(name).lower())
        except ValueError:
            raise ValueError(f"unknown collision model {name!r}; choose one of "
                             f"{', '.join(m.value for m in cls)}") from None


def make_collision(lat: Lattice, model: Collision, by_pairs: bool = False):
    """Return ``collide(f, omega) -> (f_post, rho, u)``.

    by_pairs : take the moments and rebuild the populations by pairs of opposite directions
        (:func:`.equilibrium.make_moments_pairs`): the same operator, half the arithmetic, equal
        to the direction-by-direction form to float32 rounding. The in-place streaming schemes
        use it; the two-buffer pull step keeps the direction-by-direction form.
    """
    d = lat.d
    pairs = lat.third_order
    npairs = len(pairs)
    moments = make_moments_pairs(lat) if by_pairs else make_moments(lat)
    reconstruct = make_reconstruct_pairs(lat) if by_pairs else make_reconstruct(lat)
    equilibrium = make_equilibrium(lat, by_pairs=by_pairs)
    model = Collision.parse(model)

    if model is Collision.RR:
        @ti.func
        def collide(f, omega):
            rho, u, P = moments(f)
            keep = 1.0 - omega
            A2 = ti.Matrix.zero(ti.f32, d, d)
            neq = ti.Matrix.zero(ti.f32, d, d)
            for a in ti.static(range(d)):
                for b in ti.static(range(d)):
                    eq = rho * u[a] * u[b]
                    if ti.static(a == b):
                        eq += ti.static(CS2) * rho
                    neq[a, b] = P[a, b] - eq
                    A2[a, b] = rho * u[a] * u[b] + keep * neq[a, b]
            A3 = ti.Vector.zero(ti.f32, npairs)
            for k in ti.static(range(npairs)):
                a, b = ti.static(pairs[k])
                A3[k] = rho * u[a] * u[a] * u[b] + keep * (u[b] * neq[a, a]
                                                          + 2.0 * u[a] * neq[a, b])
            return reconstruct(rho, rho * u, A2, A3), rho, u
    else:
        @ti.func
        def collide(f, omega):
            rho, u, _ = moments(f)
            return f + omega * (equilibrium(rho, u) - f), rho, u

    return collide
