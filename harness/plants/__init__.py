"""Plants: the truth the controllers fly. Each has reset() -> PlantState and
step(u, dt) -> PlantState, u = [u_gamma, u_psi] in m/s^2."""

from harness.plants.base import PlantState

__all__ = ["PlantState"]
