"""The requirements a run is judged on, defined once: names, what they mean,
their margins and the scales that make the margins comparable (``overall``)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Requirement:
    name: str
    label: str  # for sentences: "... fails on <label>"
    margin: str | None  # the robustness key that decides it (None: no margin)
    scale: float  # margin / scale enters ``overall``; its unit is the margin's


REQUIREMENTS = (
    Requirement("reached", "reaching the destination", "reached_m", 10.0),
    Requirement("no_collision", "collision avoidance", "no_collision_m", 10.0),
    Requirement("visibility", "visibility", "visibility_deg", 15.0),
    Requirement("input_bounds", "the input bounds", "input_bounds_mps2", 0.1),
    Requirement("solver", "the solver", None, 1.0),
)
REQUIREMENT_NAMES = tuple(r.name for r in REQUIREMENTS)
MARGIN_NAMES = tuple(r.margin for r in REQUIREMENTS if r.margin) + ("overall",)
LABELS = {r.name: r.label for r in REQUIREMENTS}
BY_MARGIN = {r.margin: r for r in REQUIREMENTS if r.margin}


def overall(margins: dict[str, float | None]) -> float:
    """The smallest margin, each divided by its scale (dimensionless; >= 0 exactly when
    every margined requirement holds). Two choices, stated in docs/concepts/verdicts.md:

    - an input on the box's edge is the law using its full authority, which it clips to
      itself: a non-negative ``input_bounds_mps2`` does not lower ``overall``, a negative
      one (an input outside the mission's box) does;
    - a margin that does not apply (``no_collision_m`` without obstacles) is left out.
    """
    scaled = []
    for key, value in margins.items():
        if value is None or key not in BY_MARGIN:
            continue
        if key == "input_bounds_mps2" and value >= 0.0:
            continue
        scaled.append(value / BY_MARGIN[key].scale)
    return min(scaled) if scaled else math.inf
