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


def plot_mission(sig: dict, waypoints, out_dir, title: str = "") -> list[Path]:
    """Path over the way-points, heading and rates, speeds, forces and parameter estimates."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = sig["t"]
    files = []
    wp = np.asarray(waypoints, dtype=float)

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(sig["y"], sig["x"], label="vehicle")
    ax.plot(wp[:, 1], wp[:, 0], "o--", color="grey", label="way-points")
    for i, (x, y) in enumerate(wp):
        ax.annotate(str(i), (y, x), textcoords="offset points", xytext=(4, 4))
    ax.set_xlabel("y east [m]")
    ax.set_ylabel("x north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.set_title(title or "path")
    files.append(out_dir / "path.png")
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    deg = 180.0 / math.pi
    fig, axs = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    axs[0, 0].plot(t, sig["psi_d"] * deg, label="psi_d")
    axs[0, 0].plot(t, np.unwrap(sig["psi"]) * deg, "--", label="psi")
    axs[0, 0].set_ylabel("heading [deg]")
    axs[0, 1].plot(t, wrap_angle(sig["psi"] - sig["psi_d"]) * deg)
    axs[0, 1].set_ylabel("psi - psi_d [deg]")
    axs[1, 0].plot(t, sig["u_d"], label="u_d")
    axs[1, 0].plot(t, sig["u"], "--", label="u")
    axs[1, 0].plot(t, sig["v_d"], label="v_d")
    axs[1, 0].plot(t, sig["v"], "--", label="v")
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
    for a in axs.flat:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    for a in axs[-1]:
        a.set_xlabel("t [s]")
    fig.suptitle(title)
    files.append(out_dir / "states.png")
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return files
