"""The campaign of ``harness validate``: the sweep with the ``--set`` settings in every run,
every run checked and the output folder claimed before anything flies, then flown afresh."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from harness.config.scenario import ScenarioError, load_scenario
from harness.plants.sections import check_plant_keys, override_keys
from harness.tools.exit_codes import UsageError

if TYPE_CHECKING:
    from harness.campaign.records import CampaignRecord
    from harness.verdict.summary import RunSummary


@dataclass(frozen=True)
class PreparedCampaign:
    """A campaign checked to fly: ``previous`` is validate's own earlier output of it in ``out``."""

    sweep: object  # harness.campaign.sweep.Sweep, the settings in its grid
    scenario_spec: str
    out: Path
    previous: tuple[Path, ...]


def prepare_campaign(spec: str, settings: tuple[str, ...], out: Path) -> PreparedCampaign:
    """The sweep ``spec`` with the settings; bad input raises (ScenarioError, UsageError)."""
    from harness.campaign.sweep import load_sweep

    sweep, _, scenario_spec = load_sweep(spec)
    with_settings = sweep_with_settings(sweep, settings)
    check_plant_keys(override_keys(settings), sweep.plants, f"--set, campaign '{sweep.name}'")
    check_campaign_runs(with_settings, scenario_spec)
    previous = previous_campaign(with_settings, scenario_spec, out)
    return PreparedCampaign(with_settings, scenario_spec, out, tuple(previous))


def fly_campaign(prepared: PreparedCampaign) -> tuple[CampaignRecord, list[RunSummary]]:
    """The campaign afresh, over its previous output: campaign.json and every run's summary."""
    from harness.campaign.batch import run_campaign
    from harness.campaign.rundirs import finished_runs, remove_outputs

    remove_outputs(list(prepared.previous))
    campaign = run_campaign(prepared.sweep, prepared.scenario_spec, prepared.out)
    return campaign, list(finished_runs(prepared.out).values())


def sweep_with_settings(sweep, overrides: tuple[str, ...]):
    """The sweep with each --set KEY=VALUE as a one-value grid key (every run gets it, and its
    repeat command says so); a key the sweep varies, or a part or a whole of one
    (uav.position_m against uav.position_m.1), is refused: applied after, it would cancel it."""
    from harness.config.scenario import parse_value

    grid = dict(sweep.grid)
    for assignment in overrides:
        key, text = assignment.split("=", 1)
        key = key.strip()
        varied = next((k for k in (*sweep.grid, *sweep.random) if overlaps(key, k)), None)
        if varied is not None:
            what = "this key" if varied == key else f"{varied}"
            raise UsageError(
                f"--set {key}: the campaign '{sweep.name}' varies {what}; set it in a sweep file"
            )
        grid[key] = [parse_value(text.strip())]
    return sweep.model_copy(update={"grid": grid})


def overlaps(key: str, other: str) -> bool:
    """The same scenario key, or one inside the other (`wind` and `wind.speed_mps`)."""
    return key == other or key.startswith(other + ".") or other.startswith(key + ".")


def check_campaign_runs(sweep, scenario_spec: str) -> None:
    """Every run of the campaign, with the settings, makes a valid scenario: bad input is found
    before anything flies, not as errored runs at the end (each distinct scenario loaded once)."""
    from harness.campaign.sweep import expand

    checked = set()
    for spec in expand(sweep, scenario_spec):
        if (spec.scenario, spec.overrides) in checked:
            continue
        checked.add((spec.scenario, spec.overrides))
        try:
            load_scenario(spec.scenario, spec.overrides, spec.seed)
        except ScenarioError as exc:
            source = f"--set, in run {spec.run_id} of campaign '{sweep.name}'"
            raise ScenarioError(source, exc.key, exc.message) from None


def previous_campaign(sweep, scenario_spec: str, out: Path) -> list[Path]:
    """validate's own previous output of this campaign in `out` (replaced); anything else there
    is refused (exit 2), before anything runs."""
    from harness.campaign.batch import CampaignError, previous_outputs

    try:
        return previous_outputs(out, sweep, scenario_spec)
    except CampaignError as exc:
        raise UsageError(f"--out {out.parent}: {exc}") from None
