"""Which scenario keys each plant reads. A key that no plant of a run, sweep or falsify spec
reads would change nothing, yet its values would be listed as conditions tested: where such a
key is set (--set, a sweep's grid or random, a falsify space) it is refused."""

from __future__ import annotations

from collections.abc import Iterable

from harness.config.scenario import ScenarioError

# the sections (or dotted keys) only that plant reads; every other key is read by all plants
PLANT_SECTIONS: dict[str, tuple[str, ...]] = {
    "pointmass": ("pointmass",),
    "jsbsim": (
        "aircraft",
        "autopilot",
        "jsbsim",
        "camera.boresight",
        "camera.stabilised_roll",
        "wind.turbulence",  # the point-mass flies the steady wind only
        "wind.turbulence_severity",
    ),
}
PLANTS = tuple(PLANT_SECTIONS)


def _within(key: str, section: str) -> bool:
    return key == section or key.startswith(section + ".")


def plants_reading(key: str) -> tuple[str, ...]:
    """The plants that read a dotted scenario key."""
    owners = tuple(p for p, sections in PLANT_SECTIONS.items() if any(_within(key, s) for s in sections))
    return owners or PLANTS


def override_keys(overrides: Iterable[str]) -> list[str]:
    """The dotted keys of --set KEY=VALUE assignments."""
    return [assignment.split("=", 1)[0].strip() for assignment in overrides]


def check_plant_keys(keys: Iterable[str], plants: Iterable[str], source: str, prefix: str = "") -> None:
    """ScenarioError naming ``source`` and ``prefix + key`` for the first key none of ``plants`` reads."""
    plants = list(plants)
    for key in keys:
        readers = plants_reading(key)
        if not set(readers) & set(plants):
            unread = ", ".join(s for p in PLANTS if p not in plants for s in PLANT_SECTIONS[p])
            raise ScenarioError(
                source,
                prefix + key,
                f"only the {' and '.join(readers)} plant reads it, and these runs fly {', '.join(plants)}: "
                f"expected a key {' and '.join(plants)} reads (not {unread})",
            )
