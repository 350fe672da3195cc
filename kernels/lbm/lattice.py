"""Velocity sets (D2Q9, D3Q19) as compile-time constants.

A :class:`Lattice` holds plain Python tuples, so kernels can unroll over directions with
``ti.static`` and every lattice constant folds at compile time. Lattice units: cell size 1,
time step 1, sound speed c_s^2 = 1/3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CS2 = 1.0 / 3.0


@dataclass(frozen=True)
class Lattice:
    """A DdQq velocity set.

    Attributes
    ----------
    name : str
    d : int
        Spatial dimension.
    c : tuple of q tuples of d ints
        Discrete velocities; c[0] is the rest velocity.
    w : tuple of q floats
        Quadrature weights (sum to one).
    opp : tuple of q ints
        Index of -c[i].
    """

    name: str
    d: int
    c: tuple
    w: tuple

    @property
    def q(self) -> int:
        return len(self.c)

    @property
    def opp(self) -> tuple:
        idx = {v: i for i, v in enumerate(self.c)}
        return tuple(idx[tuple(-x for x in v)] for v in self.c)

    def mirror(self, axis: int) -> tuple:
        """Index of c[i] with its component ``axis`` reversed (specular reflection)."""
        idx = {v: i for i, v in enumerate(self.c)}
        out = []
        for v in self.c:
            m = list(v)
            m[axis] = -m[axis]
            out.append(idx[tuple(m)])
        return tuple(out)

    def c_array(self) -> np.ndarray:
        """(q, d) int64."""
        return np.array(self.c, dtype=np.int64)

    def w_array(self) -> np.ndarray:
        """(q,) float64."""
        return np.array(self.w, dtype=np.float64)

    @property
    def third_order(self) -> tuple:
        """Supported third-order Hermite moments (a, a, b), a != b, as index pairs (a, b).

        Both D2Q9 and D3Q19 represent H_aab = c_a^2 c_b - c_s^2 c_b exactly; H_xyz needs the
        corner velocities of D3Q27 and is left out.
        """
        return tuple((a, b) for a in range(self.d) for b in range(self.d) if a != b)


def _d2q9() -> Lattice:
    c = [(0, 0), (1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1)]
    w = [4 / 9] + [1 / 9] * 4 + [1 / 36] * 4
    return Lattice("D2Q9", 2, tuple(c), tuple(w))


def _d3q19() -> Lattice:
    c = [(0, 0, 0)]
    w = [1 / 3]
    for a in range(3):
        for s in (1, -1):
            v = [0, 0, 0]
            v[a] = s
            c.append(tuple(v))
            w.append(1 / 18)
    for a in range(3):
        for b in range(a + 1, 3):
            for sa in (1, -1):
                for sb in (1, -1):
                    v = [0, 0, 0]
                    v[a], v[b] = sa, sb
                    c.append(tuple(v))
                    w.append(1 / 36)
    return Lattice("D3Q19", 3, tuple(c), tuple(w))


D2Q9 = _d2q9()
D3Q19 = _d3q19()
LATTICES = {"D2Q9": D2Q9, "D3Q19": D3Q19}


def get_lattice(name: str) -> Lattice:
    """Lattice by name; raises ValueError naming the known ones."""
    try:
        return LATTICES[name.upper()]
    except KeyError:
        raise ValueError(f"unknown lattice {name!r}; choose one of {', '.join(LATTICES)}") from None


def default_lattice(dim: int) -> Lattice:
    """D2Q9 in 2D, D3Q19 in 3D."""
    if dim == 2:
        return D2Q9
    if dim == 3:
        return D3Q19
    raise ValueError(f"dim must be 2 or 3, got {dim!r}")
