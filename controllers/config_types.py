"""Field types shared by the configuration models: fixed-length vectors that
say what they expected when given the wrong length."""

from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, NonNegativeFloat


def _length(n: int):
    def check(value):
        if isinstance(value, (list, tuple)) and len(value) != n:
            raise ValueError(f"expected a list of {n} numbers, got {len(value)}")
        return value

    return BeforeValidator(check)


Vec3 = Annotated[tuple[float, float, float], _length(3)]
Pair = Annotated[tuple[NonNegativeFloat, NonNegativeFloat], _length(2)]  # [lateral, longitudinal]
