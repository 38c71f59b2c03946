"""What a reviewer stumbled on in the reports, each where a test can see it, with no
simulation: settings shown as settings, not verdicts; zero wind flown once; the closest key
suggested; the paper's effort ratio only under its scenario; worst runs over distinct failures;
``harness batch --samples --set``."""

import types

import pytest

from harness.campaign.sweep import Sweep, expand, load_sweep
from harness.config.scenario import ScenarioError, load_scenario
from harness.report.document import Table, render_html, setting
from harness.report.run import parameter_tables
from harness.tools.commands import adjusted_sweep
from harness.tools.exit_codes import UsageError

pytestmark = pytest.mark.unit


def test_booleans_in_the_parameters_are_settings_not_verdict_cells():
    scenario = load_scenario("paper", ("camera.stabilised_roll=true", "tracker.enabled=false"))
    changed, every = parameter_tables(scenario)
    rows = {r[0]: r for r in changed.rows}
    assert rows["camera.stabilised_roll"][1:] == ["true", "false"]  # value, built-in default
    assert rows["tracker.enabled"][1:] == ["false", "true"]
    page = render_html(
        types.SimpleNamespace(title="t", subtitle="", sections=[], verdict="", passed=None, front=1)
    )
    assert "FAIL" not in page
    from harness.report.document import Document, Section

    html = render_html(Document("t", "", [Section("Scenario parameters", [changed, every])]))
    assert 'class="fail"' not in html and 'class="pass"' not in html
    assert "stabilised_roll = true" in html  # grouped by section in the second table
    assert (setting(True), setting(False), setting(0.5)) == ("true", "false", "0.5")


def test_only_the_keys_that_differ_from_the_defaults_are_listed_first():
    changed, _ = parameter_tables(load_scenario("paper", ("wind.speed_mps=2.0",)))
    assert [r[0] for r in changed.rows] == ["wind.speed_mps"]


def test_a_requirement_verdict_is_still_a_pass_or_fail_cell():
    from harness.report.document import Document, Section

    html = render_html(Document("t", "", [Section("s", [Table(["r", "nmpc"], [["reached", False]])])]))
    assert '<td class="fail">FAIL</td>' in html


def test_zero_wind_is_flown_once_whatever_its_direction():
    sweep = Sweep(grid={"wind.speed_mps": [0.0, 1.0, 2.0], "wind.direction_deg": [0.0, 90.0, 180.0, 270.0]})
    points = list(sweep.grid_points())
    assert len(points) == 1 + 4 + 4  # not 12
    assert sum(p["wind.speed_mps"] == 0.0 for p in points) == 1
    runs = list(expand(sweep, "paper"))
    assert sweep.run_count == len(runs) == 9 * 2  # one plant, two laws
    assert len({r.run_id for r in runs}) == len(runs)


def test_the_severity_of_no_turbulence_is_flown_once():
    sweep = Sweep(grid={"wind.turbulence": ["none", "milspec"], "wind.turbulence_severity": [2, 5]})
    assert [tuple(p.values()) for p in sweep.grid_points()] == [("none", 2), ("milspec", 2), ("milspec", 5)]


@pytest.mark.parametrize(
    "grid",
    [
        {"wind.speed_mps": [0.0, 1.0], "wind.direction_deg": [0.0, 90.0], "duration_s": [50.0, 50.0, 60.0]},
        {
            "wind.turbulence": ["none", "milspec"],
            "wind.turbulence_severity": [2, 5],
            "wind.speed_mps": [0.0, 0.0],
        },
        {"wind.direction_deg": [0.0, 90.0, 180.0], "wind.speed_mps": [2.0, 0.0], "seed": [1, 2]},
    ],
)
def test_the_point_count_is_the_number_of_points_flown(grid):
    """Counted by blocks (a 1e8-point grid is refused by its count in no time), equal to walking
    the grid point by point, duplicates and both rules included."""
    sweep = Sweep(grid=grid)
    assert sweep.point_count == sum(1 for _ in sweep.grid_points())


def test_the_default_campaign_flies_zero_wind_once():
    sweep, _, _ = load_sweep("paper-robustness")
    zero = [p for p in sweep.grid_points() if p["wind.speed_mps"] == 0.0]
    assert len(zero) == 1 and sweep.run_count == 9 * sweep.samples * 2


@pytest.mark.parametrize(
    "assignment, suggested",
    [
        ("wind.speed=2", "'wind.speed_mps'"),
        ("durationn_s=20", "'duration_s'"),
        ("obstacles.0.radius=3", "'obstacles.0.radius_m'"),
        ("wnd.speed_mps=2", "'wind'"),  # an unknown section, too
        ("navigaton.model=filter", "'navigation'"),
    ],
)
def test_an_unknown_key_suggests_the_closest_known_ones(assignment, suggested):
    with pytest.raises(ScenarioError) as caught:
        load_scenario("paper", (assignment,))
    assert "unknown key" in str(caught.value) and f"did you mean {suggested}" in str(caught.value)


def test_the_papers_effort_ratio_is_quoted_under_its_scenario_only():
    from harness.validation.plan import ScenarioRuns, ValidationPlan
    from harness.validation.text import run_lines

    s = types.SimpleNamespace
    law = s(outcome="reached", min_separation_m={"o": 12.0}, visibility=s(max_abs_lat_deg=1.0, max_abs_lon_deg=1.0),
            control_effort=2.0, inputs=s(saturated_fraction=0.0), solver=s(p99_ms=1.0), robustness=s(overall=0.5),
            passed=True)  # fmt: skip
    plan = ValidationPlan(("paper", "mirror"), plants=("pointmass",), rendered_camera=False)
    paper = run_lines(plan, ScenarioRuns("paper", "pointmass", {"nmpc": law, "pid": law}))[-1]
    mirror = run_lines(plan, ScenarioRuns("mirror", "pointmass", {"nmpc": law, "pid": law}))[-1]
    assert "0.5334" in paper and "0.5334" not in mirror and mirror.endswith("= 1.0000")


def _row(run_id, passed, overall, outcome="collision", failed=("no_collision",)):
    from harness.verdict.requirements import REQUIREMENT_NAMES

    reqs = types.SimpleNamespace(
        failed=lambda order=None: list(failed), holds=lambda name: name not in failed or passed
    )
    plant = run_id.split("-")[2]
    return types.SimpleNamespace(
        run_id=run_id, plant=plant, passed=passed, outcome=outcome, requirements=reqs,
        margin=lambda key: overall, margins=dict.fromkeys(REQUIREMENT_NAMES, overall),
    )  # fmt: skip


def test_worst_runs_are_spread_over_distinct_cells_and_causes():
    from harness.report.campaign import worst_runs

    same_cell = [
        _row(f"p000-s000{k}-jsbsim-{law}", False, -1.0 - k) for k in range(4) for law in ("nmpc", "pid")
    ]
    other = _row("p003-s0000-jsbsim-nmpc", False, -0.1, outcome="timeout", failed=("reached",))
    passed = _row("p004-s0000-jsbsim-nmpc", True, 0.4, outcome="reached", failed=())
    chosen = worst_runs([*same_cell, other, passed], 3)
    ids = [r.run_id for r in chosen]
    assert ids[0] == "p000-s0003-jsbsim-nmpc"  # the worst first
    assert "p003-s0000-jsbsim-nmpc" in ids[:2]  # another cell and cause before the same cell again
    assert len({i.split("-")[1] for i in ids if i.startswith("p000")}) == len(
        [i for i in ids if i.startswith("p000")]
    )
    assert all(not r.passed for r in chosen)  # failures before any run that passed


def test_batch_samples_and_set_shrink_and_adjust_a_builtin_sweep():
    sweep, _, spec = load_sweep("paper-robustness")
    small = adjusted_sweep(sweep, spec, 1, ("nmpc.horizon=30",))
    assert small.samples == 1 and small.grid["nmpc.horizon"] == [30]
    assert small.run_count == 9 * 1 * 2
    assert all("--set nmpc.horizon=30" in r.command for r in expand(small, spec))
    with pytest.raises(UsageError, match="varies this key"):
        adjusted_sweep(sweep, spec, None, ("wind.speed_mps=2",))
    with pytest.raises(ScenarioError, match="did you mean 'wind.speed_mps'"):
        adjusted_sweep(sweep, spec, None, ("wind.speed=2",))


def _head_on_trace(stop_x_m: float):
    """The UAV flying north at 10 m/s along y = 0 towards an obstacle moving east across its path,
    crossing y = 0 at x = 15 m when t = 1.5 s."""
    import numpy as np

    t = np.arange(0.0, stop_x_m / 10.0 + 1e-9, 0.05)
    x = 10.0 * t
    ox, oy = np.full_like(t, 15.0), 4.0 * (t - 1.5)
    return {
        "t_s": t, "x_m": x, "y_m": np.zeros_like(t), "z_m": np.zeros_like(t),
        "obs_o_x_m": ox, "obs_o_y_m": oy, "obs_o_z_m": np.zeros_like(t),
        "sep_o_m": np.hypot(ox - x, oy),
    }  # fmt: skip


def test_a_collision_is_marked_where_the_uav_met_the_surface():
    import numpy as np

    from harness.report.figures import impact_point

    tr = _head_on_trace(9.5)  # the run ends on the contact, between its last row and the next
    sep = tr["sep_o_m"]
    radius = float(sep[-1] - 0.5 * (sep[-2] - sep[-1]))  # the contact half a row past the last
    hit = impact_point(tr, "o", radius)
    assert hit is not None and hit[0] == pytest.approx(tr["x_m"][-1] + 0.25, abs=1e-9)
    assert impact_point(tr, "o", radius - 1.0) is None  # a row's closing short: no contact
    far = _head_on_trace(30.0)  # flew past: the closest approach is not its last row
    assert impact_point(far, "o", 1.0) is None and np.argmin(far["sep_o_m"]) < len(far["t_s"]) - 1


def test_fig8_draws_the_obstacle_where_it_was_at_the_closest_approach():
    import numpy as np
    from matplotlib.patches import Circle

    from harness.report.figures import planes

    tr = _head_on_trace(30.0)
    scenario = load_scenario(
        "paper", ('obstacles=[{name = "o", position_m = [15.0, -6.0, 0.0], velocity_mps = [0.0, 4.0, 0.0]}]',)
    )
    k = int(np.argmin(tr["sep_o_m"]))
    fig = planes(scenario, {"nmpc": tr})
    xy = fig.axes[0]
    centres = [
        tuple(np.round(p.center, 6))
        for p in xy.patches
        if isinstance(p, Circle) and p.get_linestyle() == "--"
    ]
    assert (round(15.0, 6), round(float(tr["obs_o_y_m"][k]), 6)) in centres
    assert any("t = " in t.get_text() for t in xy.texts)  # its label says when
    assert fig.axes[0].get_shared_x_axes().joined(fig.axes[0], fig.axes[1])  # one x axis


def test_a_campaign_folder_numbered_before_the_merge_is_still_its_own(tmp_path):
    """tests/data/campaign-wind flew zero wind from four directions (points p000-p011): a fresh
    campaign of that sweep, now 9 points, still knows those run folders as its own to replace."""
    import shutil
    from pathlib import Path

    from harness.campaign.batch import previous_outputs
    from harness.campaign.records import read_campaign

    folder = tmp_path / "campaign"
    shutil.copytree(Path(__file__).parent / "data" / "campaign-wind", folder)
    record = read_campaign(folder / "campaign.json")
    assert len(list(record.sweep.grid_points())) < len(list(record.sweep.grid_points(merge=False))) == 12
    replaced = previous_outputs(folder, record.sweep, record.scenario_spec or record.sweep.scenario)
    assert {p.name for p in replaced} >= {d.name for d in (folder / "runs").iterdir()}
