"""Validation harness for the IBVS-NMPC guidance law of Lee, Lim and Kim.

scenario (TOML) -> plant (point-mass truth) -> sensors (camera, range)
    -> tracker -> scene -> controller (controllers/: NMPC or PID) -> u -> plant
every tick -> trace -> metrics -> summary.json, trace.csv, figures
"""

__version__ = "0.1.0"
