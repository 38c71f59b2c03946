"""Perception: what the aircraft's sensors make of the truth, as the controller's Scene.

    World (truth at t) -> camera -> detections -> tracks -> Scene -> Perceived

``geometric.py`` projects each object's centre (the pinhole model, eq. 2).
Any object with ``reset()`` and ``perceive(state, world) -> Perceived`` plugs
into the closed loop.
"""

from harness.perception.geometric import (
    FrameDelivery,
    GeometricPerception,
    Perceived,
    World,
    build_scene,
    measured_positions,
)

__all__ = ["FrameDelivery", "GeometricPerception", "Perceived", "World", "build_scene", "measured_positions"]
