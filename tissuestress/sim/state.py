"""Simulator state: cell centres in a Lees-Edwards (sheared periodic) box.

Units: lengths in sqrt(A0), so with the default square box of side L = sqrt(N) the mean cell
area is 1 (docs/physics.md, "Units and box"). The box, its tilt, wrapping and minimum images
are in :mod:`.space`: box vectors a = (Lx, 0), b = (gamma_box Ly, Ly), with the tilt
``gamma_box`` derived from the stored accumulated strain ``gamma``
(gamma_box = gamma - (Lx/Ly) round(gamma Ly/Lx), in [-1/2, 1/2] for the square box).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tissuestress.sim.space import Box, minimum_image, wrap

__all__ = ["Box", "State"]


#: Centres further than this many box lengths from the origin are refused: wrapping them into
#: the box would keep only round-off (float64 spacing at 1e6 L is ~1e-10 L).
MAX_BOX_LENGTHS = 1e6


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
        far = float(np.abs(pos).max())
        if far > MAX_BOX_LENGTHS * max(box.lx, box.ly):
            raise ValueError(
                f"positions up to {far:.3g} lie more than {MAX_BOX_LENGTHS:.0e} box lengths "
                f"(box {box.lx:g} x {box.ly:g}) from the box: float64 round-off there "
                f"({np.spacing(far):.2g}) is larger than the cells, so they cannot be wrapped "
                "into the box; give centres near the box (e.g. in [0, Lx) x [0, Ly))")
        pos = wrap(pos, box, gamma)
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

    def minimum_image(self, d) -> np.ndarray:
        """Shortest periodic images of separations ``d`` (..., 2) in this box and tilt.

        See :func:`tissuestress.sim.space.minimum_image`.
        """
        return minimum_image(d, self.box, self.gamma)

    def replace(self, positions=None, gamma=None) -> State:
        """A new State with new positions and/or accumulated strain, same box."""
        return State(
            self.positions if positions is None else positions,
            self.box,
            self.gamma if gamma is None else gamma,
        )

    def sheared(self, dgamma: float) -> State:
        """Affine simple shear by ``dgamma``: r_i -> r_i + dgamma y_i x (and the box tilt).

        The centres keep their fractional coordinates (docs/physics.md, "Shear step").
        """
        pos = self.positions.copy()
        pos[:, 0] += dgamma * pos[:, 1]
        return State(pos, self.box, self.gamma + dgamma)
