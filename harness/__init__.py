"""Validation harness for the IBVS-NMPC guidance law of Lee, Lim and Kim.

scenario (TOML) -> plant (point-mass truth) -> sensors (camera, range)
    -> tracker -> scene -> controller (controllers/: NMPC or PID) -> u -> plant
every tick -> trace -> metrics -> summary.json, trace.csv, figures
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ibvs-harness")  # one version, pyproject.toml's
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"
