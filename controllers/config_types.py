"""Field types shared by the configuration models: fixed-length vectors that
say what they expected when given the wrong length."""

from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, Field, NonNegativeFloat

POSITION_LIMIT_M = 1e5  # |coordinate| of a scenario's positions: the local tangent plane's reach
SPEED_LIMIT_MPS = 100.0  # a scenario's speeds (MAVLink carries them as int16 cm/s: 327 m/s at most)


def _length(n: int):
    def check(value):
        if isinstance(value, (list, tuple)) and len(value) != n:
            raise ValueError(f"expected a list of {n} numbers, got {len(value)}")
        return tuple(value) if isinstance(value, list) else value  # a TOML array (strict: no list)

    return BeforeValidator(check)


Vec3 = Annotated[tuple[float, float, float], _length(3)]
_Coordinate = Annotated[float, Field(ge=-POSITION_LIMIT_M, le=POSITION_LIMIT_M)]
Position3 = Annotated[tuple[_Coordinate, _Coordinate, _Coordinate], _length(3)]  # NED, m
_Speed = Annotated[float, Field(ge=-SPEED_LIMIT_MPS, le=SPEED_LIMIT_MPS)]
Velocity3 = Annotated[tuple[_Speed, _Speed, _Speed], _length(3)]  # NED, m/s
Pair = Annotated[tuple[NonNegativeFloat, NonNegativeFloat], _length(2)]  # [lateral, longitudinal]
