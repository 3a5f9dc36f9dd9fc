"""Spatial safety constraint of thesis 4.2.3/4.3.2 as an altitude lower bound
computed from the horizontal plan. Distances in metres (relative drone - deck)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SafetyZone:
    """Thesis values ds = 2.0, hs = 4.0, dl = 0.5 m (section 6.2.1 / B.2)."""

    ds: float = 2.0
    hs: float = 4.0
    dl: float = 0.5
    shape: str = "square"  # or "circle"

    def __post_init__(self):
        if not (0 <= self.dl < self.ds and self.hs > 0):
            raise ValueError(f"SafetyZone needs 0 <= dl < ds and hs > 0, got dl={self.dl} ds={self.ds} hs={self.hs}")
        if self.shape not in ("square", "circle"):
            raise ValueError(f"SafetyZone.shape must be 'square' or 'circle', got {self.shape!r}")

    def radius(self, dx, dy):
        dx, dy = np.asarray(dx, float), np.asarray(dy, float)
        if self.shape == "square":
            return np.maximum(np.abs(dx), np.abs(dy))
        return np.hypot(dx, dy)

    def h_min(self, dx, dy) -> np.ndarray:
        """Altitude lower bound f_b: hs * min(1, (radius - dl)/(ds - dl)).

        Square: the max over the four half-planes (4.4a-d) with the b* logic
        folded in; circle: the circular form. Negative values mean no bound
        above the deck.
        """
        return self.hs * np.minimum(1.0, (self.radius(dx, dy) - self.dl) / (self.ds - self.dl))

    def b1(self, dx, dy) -> np.ndarray:
        """b1* = 1 where the relative position is inside the (+-ds) descent area."""
        return (self.radius(dx, dy) < self.ds).astype(float)

    def violation(self, dx, dy, h_rel) -> np.ndarray:
        """How far (m) an altitude above the deck is below the bound (<= 0 is safe)."""
        return np.maximum(self.h_min(dx, dy), 0.0) - np.asarray(h_rel, float)
