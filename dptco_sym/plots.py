"""Figures only (no computation beyond arranging arrays for matplotlib)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def paper_figures(result, out_dir=None):
    """Fig. gradient: ||ybar^i - z*|| and the global gradient norm on a log scale;
    Fig. formation: trajectories in the plane with initial, at-T and final positions."""
    figs = {"gradient": gradient_figure(result)}
    if result.y.shape[2] == 2:
        figs["formation"] = formation_figure(result)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name, fig in figs.items():
            fig.savefig(out / f"{name}.png", dpi=130, bbox_inches="tight")
            plt.close(fig)
    return figs


def gradient_figure(result):
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    err = np.linalg.norm(result.ybar_error, axis=2)  # (K, N)
    floor = 1e-300
    for i in range(err.shape[1]):
        ax.semilogy(result.t, np.maximum(err[:, i], floor), lw=1.0, label=f"agent {i + 1}" if err.shape[1] <= 8 else None)
    if getattr(result, "global_gradient", None) is not None:
        ax.semilogy(result.t, np.maximum(result.global_gradient, floor), "k--", lw=1.2,
                    label=r"$\|\sum_i \nabla \bar f^i(\bar y^i)\|$")
    ax.axvline(result.T + result.t0, color="r", ls=":", lw=1.0, label="T")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|\bar y^i - z^*\|$")
    ax.set_title(f"Convergence to the optimum ({result.method})")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return fig


def formation_figure(result):
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    y = result.y
    iT = int(np.nonzero(result.pre_T)[0][-1])
    for i in range(y.shape[1]):
        ax.plot(y[:, i, 0], y[:, i, 1], lw=0.9)
        ax.plot(*y[0, i], "kD", ms=5)
        ax.plot(*y[iT, i], "r^", ms=6)
        ax.plot(*y[-1, i], "ko", ms=4)
    for idx, colour in ((iT, "r"), (-1, "k")):
        ring = np.vstack([y[idx], y[idx][:1]])
        ax.plot(ring[:, 0], ring[:, 1], colour + "-", lw=0.8, alpha=0.7)
    ax.plot([], [], "kD", label="initial")
    ax.plot([], [], "r^", label="at T")
    ax.plot([], [], "ko", label="final")
    ax.set_aspect("equal")
    ax.set_xlabel("$y_1$")
    ax.set_ylabel("$y_2$")
    ax.set_title("Formation")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def slack_figure(t, slacks: dict, title: str):
    """Slack of Lyapunov inequalities along a trajectory (positive: the inequality holds)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, s in slacks.items():
        s = np.asarray(s)
        ax.plot(t, np.sign(s) * np.log10(1 + np.abs(s)), lw=1.0, label=name)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("sign(slack) log10(1 + |slack|)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig
