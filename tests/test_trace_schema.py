"""The trace accessor names the columns the schema lays out, and reads them back from a
written trace.csv by object name."""

import numpy as np
import pytest

from harness.sim.outputs import read_trace, trace_csv
from harness.sim.trace_schema import (
    BASE_COLUMNS,
    Trace,
    columns,
    image_columns,
    obstacle_position_columns,
    off_axis_column,
    separation_column,
    tracked_column,
)

pytestmark = pytest.mark.unit

OBSTACLES = ("o1", "wall-2")
IMAGED = ("destination", *OBSTACLES)


def _perception_columns() -> tuple[str, ...]:
    return tuple(c for n in IMAGED for c in (*image_columns(n, "true"), *image_columns(n, "det")))


def test_the_accessors_names_are_the_schemas_columns():
    laid_out = columns(OBSTACLES, ("alpha_deg",), _perception_columns())
    per_obstacle = [
        c
        for n in OBSTACLES
        for c in (separation_column(n), *obstacle_position_columns(n), off_axis_column(n), tracked_column(n))
    ]
    assert laid_out == (*BASE_COLUMNS, *_perception_columns(), *per_obstacle, "alpha_deg")
    assert separation_column("o1") == "sep_o1_m"  # the documented names, unchanged
    assert obstacle_position_columns("o1") == ("obs_o1_x_m", "obs_o1_y_m", "obs_o1_z_m")
    assert image_columns("destination", "det") == ("img_destination_det_u_px", "img_destination_det_v_px")


def test_a_written_trace_read_back_answers_by_object_name(tmp_path):
    rng = np.random.default_rng(3)
    names = columns(OBSTACLES, ("alpha_deg",), _perception_columns())
    flown = {k: rng.normal(size=5) for k in names}
    flown["status"] = np.array(["ok", "ok", "max_iterations", "ok", "nonfinite"])
    flown[image_columns("o1", "det")[0]][2] = np.nan  # not detected in that frame
    (tmp_path / "trace.csv").write_text(trace_csv(flown))

    trace = Trace(read_trace(tmp_path / "trace.csv"))
    assert trace.obstacles() == list(OBSTACLES) and trace.imaged() == list(IMAGED)
    np.testing.assert_allclose(trace.separation("o1"), flown["sep_o1_m"], rtol=1e-14)
    np.testing.assert_allclose(
        trace.obstacle_position("wall-2"),
        np.column_stack([flown[f"obs_wall-2_{a}_m"] for a in "xyz"]),
        rtol=1e-14,
    )
    u, v = trace.image_point("o1", "det")
    assert np.isnan(u[2]) and np.isfinite(np.delete(u, 2)).all()
    np.testing.assert_allclose(v, flown["img_o1_det_v_px"], rtol=1e-14)
    np.testing.assert_allclose(trace.off_axis("wall-2"), flown["obs_wall-2_offaxis_deg"], rtol=1e-14)
    assert trace.tracked("absent") is None and list(trace["status"]) == list(flown["status"])


def test_the_trace_csv_is_what_the_csv_module_writes():
    """One %-format a row must write what csv.writer writes cell by cell: floats to the digits
    asked (nan and inf included), texts quoted where CSV needs it, and read back as written."""
    import csv
    import io

    def by_the_csv_module(trace, digits):
        fmt = f"{{:.{digits}g}}".format
        cells = [
            [fmt(v) for v in c.tolist()] if c.dtype.kind == "f" else map(str, c.tolist())
            for c in trace.values()
        ]
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(trace)
        writer.writerows(zip(*cells))
        return buf.getvalue()

    plain = {
        "t_s": np.array([0.0, 0.05, 1e-300, 123456.789012345678]),
        "x_m": np.array([np.nan, -np.inf, np.inf, -0.0]),
        "iterations": np.array([3, 0, 12, 7]),
        "status": np.array(["converged", "max_iterations", "nonfinite", "converged"]),
    }
    quoted = {**plain, "status": np.array(["a,b", 'say "x"', "two\nlines", "ok"])}
    for trace in (plain, quoted):
        for digits in (15, 7):
            assert trace_csv(trace, digits) == by_the_csv_module(trace, digits)
