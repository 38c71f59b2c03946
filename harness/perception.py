"""Measurements -> the controller's Scene. The destination is a mission waypoint:
its image point is measured when in view (else predicted from the waypoint),
its depth comes from the waypoint and the navigation solution. Obstacles come
only from tracks, so an unseen obstacle does not exist for the controllers."""

from __future__ import annotations

import numpy as np

from controllers.types import ImageObject, Scene

from .plants.base import PlantState
from .sensors.camera import CameraSensor, Detection, camera_point
from .tracker import Track

_MIN_DEPTH_M = 1.0  # an object behind the camera is pinned here (LOS near +-90 deg)


def _image_object(name, camera: CameraSensor, p_cam, velocity, visible=False) -> ImageObject:
    """An object seen at a camera-frame point (a point behind the camera pinned at the minimum depth)."""
    z = max(float(p_cam[2]), _MIN_DEPTH_M)
    return ImageObject(
        name,
        camera.focal_px * p_cam[0] / z,
        camera.focal_px * p_cam[1] / z,
        z,
        tuple(map(float, velocity)),
        visible,
    )


def build_scene(
    state: PlantState,
    camera: CameraSensor,
    destination_ned,
    dest_det: Detection | None,
    detections: dict[str, Detection],
    tracks: dict[str, Track],
) -> Scene:
    dest = _image_object(
        "destination",
        camera,
        camera_point(state.camera_axes_ned, state.position_ned_m, destination_ned),
        (0.0, 0.0, 0.0),
    )
    if dest_det is not None:
        dest = ImageObject("destination", dest_det.u_px, dest_det.v_px, dest.depth_m, visible=True)
    obstacles = []
    for name, track in tracks.items():
        det = detections.get(name)
        if det is not None and det.range_m is not None:
            depth = float(camera.detection_to_camera(det)[2])
            obstacles.append(
                ImageObject(name, det.u_px, det.v_px, depth, tuple(map(float, track.velocity_ned_mps)), True)
            )
        else:
            p_cam = camera_point(
                state.camera_axes_ned, state.position_ned_m, track.predicted_position(state.time_s)
            )
            if p_cam[2] > _MIN_DEPTH_M:
                obstacles.append(_image_object(name, camera, p_cam, track.velocity_ned_mps))
    return Scene(dest, tuple(obstacles))


def measured_positions(
    state: PlantState, camera: CameraSensor, detections: dict[str, Detection]
) -> dict[str, np.ndarray]:
    """NED positions of the ranged detections (navigation + camera pose + range)."""
    return {
        name: state.position_ned_m + state.camera_axes_ned.T @ camera.detection_to_camera(det)
        for name, det in detections.items()
        if det.range_m is not None
    }
