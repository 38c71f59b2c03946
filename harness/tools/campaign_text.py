"""A campaign in lines of text, as ``harness batch`` and ``harness validate`` print it, and the
exit status of a campaign."""

from __future__ import annotations

from harness.campaign.records import CampaignRecord, PointRecord
from harness.tools.exit_codes import EXIT_FAILED, EXIT_INTERNAL, EXIT_OK


def campaign_lines(
    campaign: CampaignRecord, source: str | None = None, plant_column: bool = True, show=str
) -> list[str]:
    """The tally (with the sweep's ``source`` if given), then one line per grid point: its values
    (each through ``show``), its plant (if ``plant_column``), its law and its success rate."""
    where = f" ({source})" if source else ""
    lines = [f"campaign '{campaign.name}'{where}: {tally(campaign)}, {campaign.time_taken_s:.0f} s"]
    for point in campaign.points:
        plant = f" {point.plant:<9}" if plant_column else ""
        lines.append(f"  {point_values(point, show):<40}{plant} {point.controller:<5} {success(point)}")
    return lines


def short(value) -> str:
    """A number as short as it reads (1000.0 as 1000), anything else as written."""
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def campaign_status(campaign: CampaignRecord) -> int:
    """1 where a run that flew failed a requirement (a finding about the law, whatever the
    errored runs would have shown); else 3 where a run errored (a harness error: the campaign
    holds no pass to claim); else 0."""
    if campaign.runs_failed:
        return EXIT_FAILED
    return EXIT_INTERNAL if campaign.runs_errored else EXIT_OK


def tally(campaign: CampaignRecord) -> str:
    errored = campaign.runs_errored
    return f"{campaign.runs_finished} runs, {campaign.runs_failed} failed a requirement" + (
        f", {errored} runs errored (harness errors, not the law's)" if errored else ""
    )


def point_values(point: PointRecord, show=str) -> str:
    return ", ".join(f"{k}={show(v)}" for k, v in point.values.items()) or "nominal"


def success(point: PointRecord) -> str:
    """A grid point's success rate over the runs that flew, and its errored runs apart."""
    flown = point.runs - point.errored
    if not flown:
        return f"no run flew ({point.errored} errored)"
    lo, hi = point.success_ci95
    return f"success {100 * point.success_rate:5.1f} % [{100 * lo:.0f}, {100 * hi:.0f}] of {flown}" + (
        f" ({point.errored} errored)" if point.errored else ""
    )
