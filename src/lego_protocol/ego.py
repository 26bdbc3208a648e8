"""The ego car's body: one definition that the simulator drives, the annotator grounds goals for,
and the built-in agents and the shipped models were trained with. Agents read the body of the car
they drive from each snapshot (`Snapshot.ego`); resizing it here moves every user along."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EgoBody:
    length_m: float = 4.6
    width_m: float = 1.9
    height_m: float = 1.5
    wheelbase_m: float = 2.8
    rear_overhang_m: float = 0.9  # from the rear axle back to the rear bumper

    @property
    def centre_offset_m(self) -> float:
        """From the rear axle (the ego frame's origin) forward to the body centre."""
        return self.length_m / 2 - self.rear_overhang_m

    @property
    def front_m(self) -> float:
        """From the rear axle to the front bumper."""
        return self.length_m - self.rear_overhang_m


EGO_BODY = EgoBody()
