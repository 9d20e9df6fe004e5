"""Plots of one mission (matplotlib, Agg backend, PNG files)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from auvcosim.models.kinematics import wrap_angle


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend: the project's one matplotlib set-up, imported when first
    drawn (matplotlib is heavy and optional)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_against(ax, t, solid, dashed, labels) -> None:
    """Two signals over ``t`` on ``ax`` (a reference and what follows it, a truth and its estimate): ``solid``
    drawn solid, then ``dashed`` dashed, labelled ``labels`` = (solid's, dashed's)."""
    ax.plot(t, solid, label=labels[0])
    ax.plot(t, dashed, "--", label=labels[1])


def _path(plt, sig, wp, out_dir: Path, title: str) -> Path:
    """path.png: the track (x north up, y east right) over the way-points (their x, y)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(sig["y"], sig["x"], label="vehicle")
    ax.plot(wp[:, 1], wp[:, 0], "o--", color="grey", label="way-points")
    for i, point in enumerate(wp):
        ax.annotate(str(i), (point[1], point[0]), textcoords="offset points", xytext=(4, 4))
    ax.set_xlabel("y east [m]")
    ax.set_ylabel("x north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.set_title(title or "path")
    fig.savefig(out_dir / "path.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out_dir / "path.png"


def _start(sig: dict, waypoints, out_dir, title: str):
    """pyplot, the folder (created), path.png drawn, and the 3 x 2 panels of states.png to fill."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = _path(plt, sig, np.asarray(waypoints, dtype=float), out_dir, title)
    fig, axs = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    return plt, out_dir, [path], fig, axs


def plot_mission(sig: dict, waypoints, out_dir, title: str = "") -> list[Path]:
    """Path over the way-points, heading and rates, speeds, forces and parameter estimates."""
    plt, out_dir, files, fig, axs = _start(sig, waypoints, out_dir, title)
    t, deg = sig["t"], 180.0 / math.pi
    plot_against(axs[0, 0], t, sig["psi_d"] * deg, np.unwrap(sig["psi"]) * deg, ("psi_d", "psi"))
    axs[0, 0].set_ylabel("heading [deg]")
    axs[0, 1].plot(t, wrap_angle(sig["psi"] - sig["psi_d"]) * deg)
    axs[0, 1].set_ylabel("psi - psi_d [deg]")
    plot_against(axs[1, 0], t, sig["u_d"], sig["u"], ("u_d", "u"))
    plot_against(axs[1, 0], t, sig["v_d"], sig["v"], ("v_d", "v"))
    axs[1, 0].set_ylabel("speed [m/s]")
    axs[1, 1].plot(t, (sig["r"] - sig["r_d"]) * deg, label="r - r_d")
    axs[1, 1].set_ylabel("yaw rate error [deg/s]")
    axs[2, 0].plot(t, sig["tau_X"], label="X")
    axs[2, 0].plot(t, sig["tau_Y"], label="Y")
    axs[2, 0].plot(t, sig["tau_N"], label="N")
    axs[2, 0].set_ylabel("tau [N, N m]")
    for i in range(1, 9):
        th = sig.get(f"theta_hat{i}")      # absent for a controller FMU of your own
        if th is not None:
            axs[2, 1].plot(t, th / (abs(th[0]) if th[0] else 1.0), label=f"theta{i}")
    axs[2, 1].set_ylabel("theta^ / theta^(0)")
    return files + [_states(plt, fig, axs, out_dir, title)]


def _states(plt, fig, axs, out_dir: Path, title: str) -> Path:
    """states.png: the panels ``axs`` of ``fig`` with grids, legends, the time axis and ``title``."""
    for a in axs.flat:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    for a in axs[-1]:
        a.set_xlabel("t [s]")
    fig.suptitle(title)
    fig.savefig(out_dir / "states.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out_dir / "states.png"


def plot_mission6(sig: dict, waypoints, out_dir, title: str = "") -> list[Path]:
    """A 6-DOF mission: the path over the way-points, depth and attitude against their references, tau."""
    plt, out_dir, files, fig, axs = _start(sig, waypoints, out_dir, title)
    t, deg = sig["t"], 180.0 / math.pi
    panels = ((axs[0, 0], "z", "pos_d2", 1.0, "depth z [m]"), (axs[0, 1], "psi", "pos_d5", deg, "heading [deg]"),
              (axs[1, 0], "theta", "pos_d4", deg, "pitch [deg]"), (axs[1, 1], "phi", "pos_d3", deg, "roll [deg]"))
    for ax, name, ref, scale, label in panels:
        plot_against(ax, t, sig[ref] * scale, (np.unwrap(sig[name]) if name == "psi" else sig[name]) * scale,
                     (f"{name}_d", name))
        ax.set_ylabel(label)
    for n in ("tau_X", "tau_Y", "tau_Z"):
        axs[2, 0].plot(t, sig[n], label=n[4:])
    axs[2, 0].set_ylabel("force [N]")
    for n in ("tau_K", "tau_M", "tau_N"):
        axs[2, 1].plot(t, sig[n], label=n[4:])
    axs[2, 1].set_ylabel("moment [N m]")
    return files + [_states(plt, fig, axs, out_dir, title)]
