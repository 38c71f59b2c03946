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
_CONTACT_M = 1e-3  # a separation within this of the radius is the contact (the run ends on it)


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
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
    for n, o in enumerate(scenario.obstacles):
        track = _obstacle_track(first, o.name)
        ax.plot(*track.T, ls=":", color="gray", label="obstacle paths" if n == 0 else None)
        k = int(np.argmin(Trace(first).separation(o.name)))  # where the first run passed it closest
        c, r = track[k], o.radius_m
        ax.plot_wireframe(
            c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v),
            color="dimgray", lw=0.6, label="obstacles to scale, at the closest approach" if n == 0 else None,
        )  # fmt: skip
        ax.text(*c, f" {o.name}", color="dimgray")
    d = scenario.destination.position_m
    ax.scatter(*d, marker="*", s=160, color="green", label="destination")
    ax.scatter(*scenario.uav.position_m, marker="^", s=60, color="black", label="start")
    ax.set_xlabel("x north [m]")
    ax.set_ylabel("y east [m]")
    ax.set_zlabel("z down [m]")
    ax.invert_zaxis()
    # north and east to one scale; down exaggerated so that the climb shows (the spheres, in
    # metres, stretch with it), and the title says by how much
    spans = [np.ptp(getattr(ax, f"get_{a}lim")()) for a in "xyz"]
    flat = max(spans[0], spans[1])
    shown = max(spans[2], 0.25 * flat)
    ax.set_box_aspect((spans[0], spans[1], shown))
    stretch = shown / max(spans[2], 1e-9)
    scale = "axes to one scale" if stretch < 1.05 else f"vertical exaggerated {stretch:.0f}x"
    ax.set_title(f"Fig. 7b: trajectories, scenario '{scenario.name}' ({scale})")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def impact_point(trace: dict, name: str, radius_m: float) -> np.ndarray | None:
    """Where the UAV hit obstacle ``name``, or None: a run ends on the contact, found between its
    last recorded row and the next, so a collision is a closest approach at the last row within
    one row's closing of the surface; the point is the last row's position carried on by the
    fraction of a row the gap takes to close."""
    sep = Trace(trace).separation(name)
    if len(sep) < 2 or int(np.argmin(sep)) != len(sep) - 1:
        return None
    gap, closing = sep[-1] - radius_m, sep[-2] - sep[-1]
    if gap > closing * (1.0 + 1e-6) + _CONTACT_M or closing <= 0.0:
        return None
    pos = np.array([trace[k][-1] for k in ("x_m", "y_m", "z_m")])
    step = pos - np.array([trace[k][-2] for k in ("x_m", "y_m", "z_m")])
    return pos + step * max(0.0, gap) / closing


def planes(scenario: Scenario, runs: dict[str, dict]):
    """Fig. 8: the two planes on one x axis (shared limits), each obstacle drawn where it was at
    each run's closest approach to it (an impact marked where the UAV entered it), the moving
    ones also every _OBSTACLE_MARK_S seconds, with an arrow along their motion."""
    fig, (ax_xy, ax_xz) = plt.subplots(2, 1, figsize=(9, 8), sharex=True)
    first_dots = True
    for label, tr in runs.items():
        ax_xy.plot(tr["x_m"], tr["y_m"], label=label.upper(), **_style(label))
        ax_xz.plot(tr["x_m"], tr["z_m"], label=label.upper(), **_style(label))
        idx = _marks(tr)
        dots = f"UAV every {_OBSTACLE_MARK_S:g} s" if first_dots else None
        ax_xy.plot(tr["x_m"][idx], tr["y_m"][idx], "o", ms=3, color=_style(label).get("color"), label=dots)
        first_dots = False
    first = next(iter(runs.values()))
    radius = {o.name: o.radius_m for o in scenario.obstacles}
    impact_labelled = closest_labelled = False
    for o in scenario.obstacles:
        track = _obstacle_track(first, o.name)
        moving = np.any(np.asarray(o.velocity_mps) != 0.0)
        for k in _marks(first) if moving else []:
            k = min(k, len(track) - 1)
            ax_xy.add_patch(Circle(track[k, :2], o.radius_m, fill=False, color="lightgray"))
        if moving:
            ax_xy.plot(track[:, 0], track[:, 1], ls=":", lw=0.8, color="gray")
        for label, tr in runs.items():
            k = int(np.argmin(Trace(tr).separation(o.name)))
            at = _obstacle_track(tr, o.name)[k]
            colour = _style(label).get("color", "gray")
            ax_xy.add_patch(Circle(at[:2], o.radius_m, fill=False, color=colour, lw=1.2, ls="--"))
            ax_xz.add_patch(Circle(at[[0, 2]], o.radius_m, fill=False, color=colour, lw=1.2, ls="--"))
            hit = impact_point(tr, o.name, radius[o.name])
            if hit is not None:
                ax_xy.plot(
                    hit[0], hit[1], "X", ms=11, color="black", label=None if impact_labelled else "impact"
                )
                ax_xz.plot(hit[0], hit[2], "X", ms=11, color="black")
                impact_labelled = True
            elif not closest_labelled:
                ax_xy.plot([], [], ls="--", color="gray", label="obstacle at the closest approach")
                closest_labelled = True
            if moving:
                v = np.asarray(o.velocity_mps[:2], float)
                step = 3.0 * o.radius_m * v / max(np.linalg.norm(v), 1e-9)
                ax_xy.annotate("", at[:2] + step, at[:2], arrowprops=dict(arrowstyle="->", color=colour))
            ax_xy.annotate(
                f"{o.name} (t = {tr['t_s'][k]:.0f} s)", at[:2], xytext=(6, 6), textcoords="offset points",
                color="dimgray", fontsize=8,
            )  # fmt: skip
    for ax, j in ((ax_xy, 1), (ax_xz, 2)):
        d = scenario.destination.position_m
        ax.plot(d[0], d[j], "*", ms=14, color="green")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    ax_xz.set_xlabel("x north [m]")
    ax_xy.set_ylabel("y east [m]")
    ax_xz.set_ylabel("z down [m]")
    ax_xz.invert_yaxis()
    ax_xy.set_title(
        "Fig. 8: x-y and x-z planes (dashed: each obstacle at each run's closest approach; "
        f"grey: moving ones every {_OBSTACLE_MARK_S:g} s)",
        fontsize=9,
    )
    ax_xy.legend(fontsize=8)
    fig.tight_layout()
    return fig


def off_axis(scenario: Scenario, runs: dict[str, dict]):
    """Each obstacle's off-axis angle (from the camera's axis) against the threat gate the NMPC
    avoids within (eq. (25)-(26): nmpc.los_threshold_deg), over time; None for a trace without it."""
    gate = scenario.nmpc.los_threshold_deg
    fig, ax = plt.subplots(figsize=(9, 3.4))
    drawn = False
    styles = ("-", "--", ":", "-.")
    for label, tr in runs.items():
        for n, o in enumerate(scenario.obstacles):
            angle = Trace(tr).off_axis(o.name)
            if angle is None:
                continue
            style = dict(_style(label), ls=styles[n % len(styles)])
            ax.plot(tr["t_s"], angle, label=f"{label.upper()} {o.name}", **style)
            drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.axhline(gate, color="orange", lw=1.2, label=f"threat gate {gate:g} deg")
    ax.set_ylim(0, min(180.0, 4 * gate))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("obstacle off-axis angle [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    ax.set_title("Obstacles' off-axis angle against the threat gate (below it: a threat the NMPC avoids)")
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
    angles = off_axis(scenario, runs)
    if angles is not None:
        out.append(("each obstacle's off-axis angle against the NMPC's threat gate", angles))
    if all("u_gamma_ach" in tr for tr in runs.values()):
        out.append(("Autopilot: commanded against achieved", autopilot(scenario, runs)))
    return out
