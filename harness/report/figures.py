"""The paper's figures for one run or an overlay of runs (NMPC thick, PID thin):
Fig. 7b 3-D trajectory, Fig. 8 x-y and x-z planes with the obstacles, Fig. 9
LOS with the valid area and the saturation, Fig. 10 input histories."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from harness.config.scenario import Scenario
from harness.sim.outputs import write_atomic
from harness.sim.trace_schema import Trace

FIGURES = ("fig7b_trajectory_3d.png", "fig8_planes.png", "fig9_los.png", "fig10_inputs.png")
_STYLE = {"nmpc": dict(lw=2.4, color="tab:blue"), "pid": dict(lw=1.0, color="tab:red")}
_OBSTACLE_MARK_S = 10.0  # the moving obstacles are drawn every this many seconds


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def _style(label: str) -> dict:
    return _STYLE.get(label, dict(lw=1.5))


def _obstacle_track(trace: dict, name: str) -> np.ndarray:
    return Trace(trace).obstacle_position(name)


def _marks(trace: dict) -> np.ndarray:
    t = trace["t_s"]
    return np.searchsorted(t, np.arange(0.0, t[-1] + 1e-9, _OBSTACLE_MARK_S))


def trajectory_3d(scenario: Scenario, runs: dict[str, dict]):
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    for label, tr in runs.items():
        ax.plot(tr["x_m"], tr["y_m"], tr["z_m"], label=label.upper(), **_style(label))
    first = next(iter(runs.values()))
    for o in scenario.obstacles:
        track = _obstacle_track(first, o.name)
        ax.plot(*track.T, ls=":", color="gray")
        ax.scatter(*track[0], marker="o", color="gray", s=30)
        ax.text(*track[0], f" {o.name}", color="gray")
    d = scenario.destination.position_m
    ax.scatter(*d, marker="*", s=160, color="green", label="destination")
    ax.scatter(*scenario.uav.position_m, marker="^", s=60, color="black", label="start")
    ax.set_xlabel("x north [m]")
    ax.set_ylabel("y east [m]")
    ax.set_zlabel("z down [m]")
    ax.invert_zaxis()
    ax.set_title(f"Fig. 7b: trajectories, scenario '{scenario.name}'")
    ax.legend(loc="upper left")
    fig.tight_layout()
    return fig


def planes(scenario: Scenario, runs: dict[str, dict]):
    fig, (ax_xy, ax_xz) = plt.subplots(2, 1, figsize=(9, 8))
    for label, tr in runs.items():
        ax_xy.plot(tr["x_m"], tr["y_m"], label=label.upper(), **_style(label))
        ax_xz.plot(tr["x_m"], tr["z_m"], label=label.upper(), **_style(label))
        idx = _marks(tr)
        ax_xy.plot(tr["x_m"][idx], tr["y_m"][idx], "o", ms=3, color=_style(label).get("color"))
    first = next(iter(runs.values()))
    for o in scenario.obstacles:
        track = _obstacle_track(first, o.name)
        moving = np.any(np.asarray(o.velocity_mps) != 0.0)
        for k in _marks(first) if moving else [0]:
            k = min(k, len(track) - 1)
            ax_xy.add_patch(Circle(track[k, :2], o.radius_m, fill=False, color="gray"))
            ax_xz.add_patch(Circle(track[k, [0, 2]], o.radius_m, fill=False, color="gray"))
        ax_xy.annotate(o.name, track[0, :2], color="gray")
    for ax, j in ((ax_xy, 1), (ax_xz, 2)):
        d = scenario.destination.position_m
        ax.plot(d[0], d[j], "*", ms=14, color="green")
        ax.set_xlabel("x north [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    ax_xy.set_ylabel("y east [m]")
    ax_xz.set_ylabel("z down [m]")
    ax_xz.invert_yaxis()
    ax_xy.set_title(f"Fig. 8: x-y and x-z planes (circles: obstacles every {_OBSTACLE_MARK_S:g} s)")
    ax_xy.legend()
    fig.tight_layout()
    return fig


def los(scenario: Scenario, runs: dict[str, dict]):
    bound = scenario.requirements.visibility_deg
    sat = scenario.nmpc.los_sat_deg
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, key, title in ((axes[0], "dest_lat_deg", "lateral"), (axes[1], "dest_lon_deg", "longitudinal")):
        for label, tr in runs.items():
            ax.plot(tr["t_s"], tr[key], label=label.upper(), **_style(label))
        ax.axhspan(-bound, bound, color="green", alpha=0.08, label=f"valid area +-{bound:g} deg")
        for s in (-sat, sat):
            ax.axhline(s, ls="--", color="orange", lw=1)
        ax.set_ylabel(f"{title} LOS [deg]")
        ax.set_ylim(-1.6 * bound, 1.6 * bound)
        ax.grid(alpha=0.3)
    axes[0].plot([], [], ls="--", color="orange", label=f"saturation +-{sat:g} deg")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title("Fig. 9: destination line of sight")
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def inputs(scenario: Scenario, runs: dict[str, dict]):
    nm = scenario.nmpc
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for label, tr in runs.items():
        axes[0].plot(tr["t_s"], tr["u_gamma_cmd"], label=label.upper(), **_style(label))
        axes[1].plot(tr["t_s"], tr["u_psi_cmd"], label=label.upper(), **_style(label))
    for ax, lo, hi, name in (
        (axes[0], nm.u_gamma_min_mps2, nm.u_gamma_max_mps2, "u_gamma"),
        (axes[1], -nm.u_psi_max_mps2, nm.u_psi_max_mps2, "u_psi"),
    ):
        for v in (lo, hi):
            ax.axhline(v, ls="--", color="gray", lw=1)
        margin = 0.25 * (hi - lo)
        ax.set_ylim(lo - margin, hi + margin)
        ax.set_ylabel(f"{name} [m/s^2]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title("Fig. 10: input histories (dashed: Table II ranges)")
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def autopilot(scenario: Scenario, runs: dict[str, dict]):
    """JSBSim runs: commanded against achieved accelerations, airspeed, attitude, surfaces."""
    fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    for label, tr in runs.items():
        st = _style(label)
        t = tr["t_s"]
        axes[0].plot(
            t, tr["u_gamma_cmd"], ls="--", lw=1, color=st.get("color"), label=f"{label.upper()} commanded"
        )
        axes[0].plot(
            t, tr["u_gamma_ach"], lw=1, color=st.get("color"), alpha=0.6, label=f"{label.upper()} achieved"
        )
        axes[1].plot(t, tr["u_psi_cmd"], ls="--", lw=1, color=st.get("color"))
        axes[1].plot(t, tr["u_psi_ach"], lw=1, color=st.get("color"), alpha=0.6)
        axes[2].plot(t, tr["airspeed_mps"], lw=1, color=st.get("color"))
        axes[3].plot(t, tr["phi_deg"], lw=1, color=st.get("color"), label=f"{label.upper()} bank")
        axes[3].plot(t, tr["alpha_deg"], lw=1, ls=":", color=st.get("color"), label=f"{label.upper()} alpha")
        axes[3].plot(
            t, tr["beta_deg"], lw=1, ls="-.", color=st.get("color"), label=f"{label.upper()} sideslip"
        )
        for key, ls in (("elevator_deg", "-"), ("aileron_deg", "--"), ("rudder_deg", ":")):
            axes[4].plot(t, tr[key], lw=1, ls=ls, color=st.get("color"), label=f"{label.upper()} {key[:-4]}")
    axes[2].axhline(scenario.uav.airspeed_mps, color="gray", ls="--", lw=1)
    for ax, ylabel in zip(
        axes, ("u_gamma [m/s^2]", "u_psi [m/s^2]", "airspeed [m/s]", "angles [deg]", "surfaces [deg]")
    ):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[3].legend(fontsize=7, loc="upper right")
    axes[4].legend(fontsize=7, loc="upper right")
    axes[0].set_title("Autopilot: commanded (dashed) against achieved accelerations, attitude, surfaces")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def write_figures(scenario: Scenario, runs: dict[str, dict], out_dir: Path) -> list[Path]:
    """The paper's four figures into out_dir (and the autopilot's on JSBSim);
    ``runs`` maps a label (controller) to its trace."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / name for name in FIGURES]
    for draw, p in zip((trajectory_3d, planes, los, inputs), paths):
        _save(draw(scenario, runs), p)
    if all("u_gamma_ach" in tr for tr in runs.values()):
        paths.append(out_dir / "fig_autopilot.png")
        _save(autopilot(scenario, runs), paths[-1])
    return paths


def paper_figures(scenario: Scenario, runs: dict[str, dict]) -> list[tuple[str, object]]:
    """(caption, matplotlib figure) of every figure for these runs, for reports."""
    out = [
        ("Fig. 7b: trajectories", trajectory_3d(scenario, runs)),
        ("Fig. 8: x-y and x-z planes with the obstacles", planes(scenario, runs)),
        ("Fig. 9: destination line of sight, valid area and saturation", los(scenario, runs)),
        ("Fig. 10: inputs and their ranges", inputs(scenario, runs)),
    ]
    if all("u_gamma_ach" in tr for tr in runs.values()):
        out.append(("Autopilot: commanded against achieved", autopilot(scenario, runs)))
    return out
