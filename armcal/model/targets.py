"""Reference targets: plumb lines carrying lights at taped heights, and the cross reference.

Every taped value carries its uncertainty (1 sigma, mm). World coordinates are the robot's
base frame (z up), mm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from armcal.base.transforms import FloatArray

ReferenceKind = Literal["plumb", "cross"]
TargetRole = Literal["vertical", "horizontal"]

DEFAULT_POSITION_SIGMA_MM: Final = 5.0  # where the line hangs, taped on the floor
DEFAULT_HEIGHT_SIGMA_MM: Final = 1.0  # a light's height taped along the line (thesis: ~1 mm)


@dataclass(frozen=True)
class Target:
    """One light: id (e.g. "A2"), nominal (taped) position and its 1-sigma uncertainty, mm."""

    id: str
    position_mm: tuple[float, float, float]
    sigma_mm: tuple[float, float, float]
    reference: str
    role: TargetRole = "vertical"

    @property
    def position(self) -> FloatArray:
        return np.array(self.position_mm, dtype=float)


@dataclass(frozen=True)
class Reference:
    """A plumb line (lights on one vertical) or a cross reference (the vertical plus a
    horizontal pair of lights, chapter 7's recommendation)."""

    name: str
    kind: ReferenceKind
    targets: tuple[Target, ...]

    @classmethod
    def plumb_line(
        cls,
        name: str,
        x_mm: float,
        y_mm: float,
        heights_mm: list[float] | tuple[float, ...],
        *,
        position_sigma_mm: float = DEFAULT_POSITION_SIGMA_MM,
        height_sigma_mm: float = DEFAULT_HEIGHT_SIGMA_MM,
    ) -> Reference:
        """Lights numbered from the bottom: name + "1" is the lowest."""
        order = np.argsort(heights_mm)
        targets = tuple(
            Target(
                id=f"{name}{rank + 1}",
                position_mm=(float(x_mm), float(y_mm), float(heights_mm[index])),
                sigma_mm=(position_sigma_mm, position_sigma_mm, height_sigma_mm),
                reference=name,
            )
            for rank, index in enumerate(order)
        )
        return cls(name, "plumb", targets)

    @classmethod
    def cross(
        cls,
        name: str,
        x_mm: float,
        y_mm: float,
        heights_mm: list[float] | tuple[float, ...],
        *,
        horizontal_height_mm: float,
        horizontal_half_span_mm: float,
        azimuth_rad: float,
        position_sigma_mm: float = DEFAULT_POSITION_SIGMA_MM,
        height_sigma_mm: float = DEFAULT_HEIGHT_SIGMA_MM,
    ) -> Reference:
        """The plumb line plus two lights at one height, either side of the line along the
        horizontal direction `azimuth_rad` (from base x, about z): ids name + "L", name + "R"."""
        line = cls.plumb_line(name, x_mm, y_mm, heights_mm, position_sigma_mm=position_sigma_mm,
                              height_sigma_mm=height_sigma_mm)
        direction = np.array([np.cos(azimuth_rad), np.sin(azimuth_rad)])
        pair = tuple(
            Target(
                id=f"{name}{side}",
                position_mm=(float(x_mm + sign * horizontal_half_span_mm * direction[0]),
                             float(y_mm + sign * horizontal_half_span_mm * direction[1]),
                             float(horizontal_height_mm)),
                sigma_mm=(position_sigma_mm, position_sigma_mm, height_sigma_mm),
                reference=name,
                role="horizontal",
            )
            for side, sign in (("L", -1.0), ("R", 1.0))
        )
        return cls(name, "cross", line.targets + pair)

    def positions(self) -> FloatArray:
        """Nominal positions (N, 3), mm, in the order of `targets`."""
        return np.array([target.position_mm for target in self.targets], dtype=float)

    @property
    def vertical_targets(self) -> tuple[Target, ...]:
        return tuple(t for t in self.targets if t.role == "vertical")

    def target(self, target_id: str) -> Target:
        for target in self.targets:
            if target.id == target_id:
                return target
        raise KeyError(f"reference {self.name} has no target {target_id!r}; it has "
                       f"{[t.id for t in self.targets]}")


def all_targets(references: tuple[Reference, ...] | list[Reference]) -> tuple[Target, ...]:
    return tuple(target for reference in references for target in reference.targets)
