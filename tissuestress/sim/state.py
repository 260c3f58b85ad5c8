"""Simulator state: cell centres in a Lees-Edwards (sheared periodic) box.

Units: lengths in sqrt(A0), so with the default square box of side L = sqrt(N) the mean cell
area is 1 (PHYSICS.md, "Units and state"). The box is the rectangle Lx x Ly whose top and
bottom images are displaced by the tilt: box vectors a = (Lx, 0), b = (gamma_box Ly, Ly).

The accumulated strain ``gamma`` is stored; the tilt ``gamma_box`` is derived from it. The
lattice spanned by (a, b) is unchanged when gamma_box changes by Lx/Ly (one box width of
horizontal image displacement), so gamma_box = gamma - (Lx/Ly) round(gamma Ly/Lx) lies in
[-Lx/(2 Ly), Lx/(2 Ly)]; for the square box this is the usual gamma - round(gamma) in
[-1/2, 1/2].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Box", "State"]


@dataclass(frozen=True)
class Box:
    """A rectangular periodic box Lx x Ly (model units), sheared by a Lees-Edwards tilt.

    Parameters
    ----------
    lx, ly : float
        Side lengths (model units, sqrt(A0)), both > 0.
    """

    lx: float
    ly: float

    def __post_init__(self):
        lx, ly = float(self.lx), float(self.ly)
        if not (np.isfinite(lx) and np.isfinite(ly) and lx > 0 and ly > 0):
            raise ValueError(f"box sides must be finite and positive, got ({self.lx}, {self.ly})")
        object.__setattr__(self, "lx", lx)
        object.__setattr__(self, "ly", ly)

    @property
    def area(self) -> float:
        """Box area Lx * Ly (model units squared)."""
        return self.lx * self.ly

    @property
    def period(self) -> float:
        """The strain period Lx / Ly: gamma and gamma + period give the same periodic lattice."""
        return self.lx / self.ly

    def tilt(self, gamma: float) -> float:
        """Box tilt gamma_box in [-period/2, period/2] equivalent to accumulated strain ``gamma``."""
        per = self.period
        return float(gamma - per * np.round(gamma / per))

    def vectors(self, gamma: float) -> np.ndarray:
        """Box vectors as rows, shape (2, 2): a = (Lx, 0), b = (gamma_box Ly, Ly)."""
        return np.array([[self.lx, 0.0], [self.tilt(gamma) * self.ly, self.ly]])

    @classmethod
    def make(cls, box, n: int) -> Box:
        """Coerce ``box`` (None, a side L, a pair (Lx, Ly) or a Box) for ``n`` cells."""
        if box is None:
            side = float(np.sqrt(n))
            return cls(side, side)
        if isinstance(box, Box):
            return box
        arr = np.asarray(box, dtype=float)
        if arr.ndim == 0:
            return cls(float(arr), float(arr))
        if arr.shape == (2,):
            return cls(float(arr[0]), float(arr[1]))
        raise ValueError(f"box must be a side L, a pair (Lx, Ly) or a Box, got {box!r}")


def wrap_positions(positions: np.ndarray, box: Box, gamma: float) -> np.ndarray:
    """Wrap centres into the rectangle [0, Lx) x [0, Ly) using the Lees-Edwards images.

    Parameters
    ----------
    positions : (N, 2) float64
    box : Box
    gamma : float
        Accumulated strain (only the tilt matters).

    Returns
    -------
    (N, 2) float64, a new array.
    """
    tilt = box.tilt(gamma)
    out = np.array(positions, dtype=np.float64, copy=True)
    nb = np.floor(out[:, 1] / box.ly)
    out[:, 1] -= nb * box.ly
    out[:, 0] -= nb * tilt * box.ly
    out[:, 0] -= np.floor(out[:, 0] / box.lx) * box.lx
    # floor() round-off can leave a coordinate equal to the side; fold it to 0
    out[out[:, 0] >= box.lx, 0] = 0.0
    out[out[:, 1] >= box.ly, 1] = 0.0
    return out


@dataclass(frozen=True, eq=False)
class State:
    """Cell centres in a sheared periodic box; immutable.

    Parameters
    ----------
    positions : array_like, (N, 2)
        Cell centres, model units. Wrapped into [0, Lx) x [0, Ly) on construction.
    box : None, float, (float, float) or Box
        A side L, a pair (Lx, Ly), or None for the square box L = sqrt(N) (A0 = 1).
    gamma : float
        Accumulated shear strain; the box tilt ``gamma_box`` is derived from it.

    Attributes
    ----------
    n : int
        Number of cells.
    gamma_box : float
        The tilt in [-Lx/(2Ly), Lx/(2Ly)] (``[-1/2, 1/2]`` for a square box).
    """

    positions: np.ndarray
    box: Box | None = None
    gamma: float = 0.0

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise ValueError(f"positions must have shape (N, 2), got {pos.shape}")
        if pos.shape[0] < 3:
            raise ValueError(f"a Voronoi tissue needs at least 3 cells, got {pos.shape[0]}")
        if not np.all(np.isfinite(pos)):
            raise ValueError("positions contain NaN or infinite values")
        gamma = float(self.gamma)
        if not np.isfinite(gamma):
            raise ValueError(f"gamma must be finite, got {self.gamma}")
        box = Box.make(self.box, pos.shape[0])
        pos = wrap_positions(pos, box, gamma)
        pos.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "gamma", gamma)

    @property
    def n(self) -> int:
        """Number of cells N."""
        return self.positions.shape[0]

    @property
    def gamma_box(self) -> float:
        """Box tilt equivalent to ``gamma`` (see module docstring)."""
        return self.box.tilt(self.gamma)

    @property
    def box_vectors(self) -> np.ndarray:
        """Rows a = (Lx, 0), b = (gamma_box Ly, Ly); shape (2, 2)."""
        return self.box.vectors(self.gamma)

    @property
    def area(self) -> float:
        """Box area Lx Ly (equals N for the default box, A0 = 1)."""
        return self.box.area

    def fractional(self) -> np.ndarray:
        """Fractional coordinates s with r = s_a a + s_b b; shape (N, 2)."""
        return np.linalg.solve(self.box_vectors.T, self.positions.T).T

    def replace(self, positions=None, gamma=None) -> State:
        """A new State with new positions and/or accumulated strain, same box."""
        return State(
            self.positions if positions is None else positions,
            self.box,
            self.gamma if gamma is None else gamma,
        )

    def sheared(self, dgamma: float) -> State:
        """Affine simple shear by ``dgamma``: r_i -> r_i + dgamma y_i x (and the box tilt).

        The centres keep their fractional coordinates (PHYSICS.md, "Shear step").
        """
        pos = self.positions.copy()
        pos[:, 0] += dgamma * pos[:, 1]
        return State(pos, self.box, self.gamma + dgamma)
