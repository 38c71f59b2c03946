"""Navigation in the loop: what the controllers are told about their own state.

    plant truth (per control step) -> sensors.py (GPS, IMU delta-angle/velocity, attitude and
        heading reference, barometer, pitot; each its own random stream)
        -> ekf.py (loosely coupled INS/GPS error-state EKF: position, velocity, attitude,
           IMU biases, GPS bias, wind)
        -> navigator.py (the estimate as the controllers' VehicleState, trace columns, NEES)

``navigation.model = "truth"`` (the default) bypasses all of it: the controllers get the truth.
This package opens nothing from the config at import (presets.py is plain data), so the
scenario schema can import its presets."""
