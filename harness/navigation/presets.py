"""Sensor presets for ``[navigation] preset``: typical small-UAV values, each with its source.

A preset supplies every navigation key that the scenario file and ``--set`` leave out; a key
given a value (even the schema's default) keeps it. ``"none"`` supplies nothing.

``ublox-m8-mems``: a u-blox M8-class GNSS receiver and a MEMS IMU of the kind small autopilots
carry (InvenSense MPU-6000 / ICM-20602 class), a magnetometer heading, a barometer and an
MS4525DO-class differential-pressure pitot:

- GPS: u-blox NEO-M8 data sheet (UBX-15031086): horizontal accuracy 2.5 m CEP (GPS + GLONASS),
  which is about 2.1 m of 1-sigma per axis; split here as a slow bias of 2.0 m (1-sigma, the
  CEP's dominant part: atmosphere and orbits, correlated over minutes; ArduPilot SITL's
  SIM_GPS_DRIFTALT models the same slow drift) and 0.5 m of white noise per fix (ArduPilot
  EKF3's EK3_POSNE_M_NSE default); velocity accuracy 0.05 m/s (data sheet); 5 Hz, the
  receiver's usual rate on autopilots (ArduPilot's GPS_RATE_MS default 200 ms, SIM_GPS_HZ 5);
  0.12 s of latency (ArduPilot's u-blox driver's default delay, 120 ms); no dropouts.
- IMU: MPU-6000 data sheet: gyro rate noise 0.005 deg/s/sqrt(Hz), about 0.03 deg/s per
  20 Hz sample; accelerometer 400 ug/sqrt(Hz), about 0.02 m/s^2 per 20 Hz sample; residual
  biases after the start-up calibration taken as 0.1 deg/s and 0.05 m/s^2 (5 mg).
- Attitude reference (accelerometer tilt, magnetometer heading): 1 deg of tilt and 3 deg of
  heading noise per sample, the order of a small AHRS's figures (PX4 SIH and ArduPilot SITL
  leave the magnetometer's noise to the user; 2-5 deg are the values quoted for compass
  headings near motors).
- Barometer: 0.2 m of noise (ArduPilot SITL's SIM_BARO_RND default 0.2), no drift
  (SIM_BARO_DRIFT default 0).
- Pitot: MS4525DO (1 psi) noise of about 1 Pa, which at 5 m/s (q = 15 Pa) is 0.3 m/s of
  airspeed, and a residual zero offset of about 3 Pa after the start-up zeroing, 0.5 m/s at
  5 m/s (ArduPilot SITL's SIM_ARSPD_RND and SIM_ARSPD_OFS are the same two errors in Pa).
"""

from __future__ import annotations

PRESETS: dict[str, dict[str, float]] = {
    "none": {},
    "ublox-m8-mems": {
        "gps_rate_hz": 5.0,
        "gps_noise_m": 0.5,
        "gps_vel_noise_mps": 0.05,
        "gps_bias_m": 2.0,
        "gps_bias_tau_s": 60.0,
        "gps_latency_s": 0.12,
        "gyro_noise_dps": 0.03,
        "gyro_bias_dps": 0.1,
        "accel_noise_mps2": 0.02,
        "accel_bias_mps2": 0.05,
        "tilt_noise_deg": 1.0,
        "heading_noise_deg": 3.0,
        "baro_noise_m": 0.2,
        "airspeed_noise_mps": 0.3,
        "airspeed_bias_mps": 0.5,
    },
}
