"""One random generator per noise source, spawned from the run's seed: switching
one source on (or adding a new one) leaves every other source's draws unchanged.

A stream's generator is the child ``index`` of ``SeedSequence(seed)``, so it is
the same whichever other streams a run uses."""

from __future__ import annotations

import numpy as np

# append only: a stream's index is its identity
STREAMS = (
    "pixel_noise",
    "range_noise",
    "frame_drops",
    "turbulence",
    "tracker",
    "navigation",
    "scene",
    "perception_errors",
)


def stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STREAMS.index(name),)))


def navigation_stream(seed: int, sensor: str) -> np.random.Generator:
    """The generator of one navigation sensor: a child of the "navigation" stream, by name, so
    that adding a sensor leaves the others' draws (and every other stream) unchanged. The name
    is the key's bytes, so at most 8 ASCII characters (longer ones could share a key)."""
    if len(sensor.encode()) > 8:
        raise ValueError(f"navigation stream name {sensor!r}: expected at most 8 bytes")
    key = int.from_bytes(sensor.encode()[:8].ljust(8, b"\0"), "big") % 2**63
    ss = np.random.SeedSequence(seed, spawn_key=(STREAMS.index("navigation"), key))
    return np.random.default_rng(ss)


def stream_seed(seed: int, name: str) -> int:
    """A 31-bit seed for a generator outside numpy (JSBSim's turbulence)."""
    ss = np.random.SeedSequence(seed, spawn_key=(STREAMS.index(name),))
    return int(ss.generate_state(1)[0] % 2**31)
