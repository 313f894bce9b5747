"""Figures: trajectories over the formation, coverage over time, GPG vs CAPT time to goals
(the paper's Fig. 5) and training curves GPG vs VPG (Fig. 2). Matplotlib, Agg backend."""
from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_trajectories(t, positions, goals, obstacles, title: str, path: Path, robot_radius: float = 0.1) -> Path:
    """Paths [T, N, 2] from starts (grey) to final positions (blue) over goals (red circles)."""
    fig, ax = plt.subplots(figsize=(7, 6))
    stride = max(1, positions.shape[1] // 300)  # thin the lines of very large swarms
    for robot in range(0, positions.shape[1], stride):
        ax.plot(positions[:, robot, 0], positions[:, robot, 1], lw=0.5, alpha=0.5, color="tab:blue")
    ax.scatter(positions[0, :, 0], positions[0, :, 1], s=6, color="0.5", label="start")
    ax.scatter(goals[:, 0], goals[:, 1], s=30, facecolors="none", edgecolors="tab:red", label="goal")
    ax.scatter(positions[-1, :, 0], positions[-1, :, 1], s=6, color="tab:blue", label=f"t = {t[-1]:.1f} s")
    for x, y, r in np.asarray(obstacles).reshape(-1, 3):
        ax.add_patch(plt.Circle((x, y), r, color="0.3", alpha=0.6))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_coverage(curves: dict[str, tuple[np.ndarray, np.ndarray]], path: Path, capt: dict[str, float] | None = None) -> Path:
    """Coverage (share of goals covered) over time for each named run; CAPT makespans as dashed lines."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, (t, share) in curves.items():
        line, = ax.plot(t, share, lw=1.2, label=name)
        if capt and name in capt:
            ax.axvline(capt[name], color=line.get_color(), ls="--", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("coverage")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    if len(curves) <= 12:
        ax.legend(fontsize=7, ncol=2)
    ax.set_title("coverage over time (dashed: CAPT makespan)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_time_to_goals(metrics: list[dict], path: Path) -> Path:
    """Bars of time to cover all goals, GPG vs CAPT, per scenario (paper Fig. 5); x marks never covered."""
    names = [m["scenario"] for m in metrics]
    gpg = [m["time_to_cover_all_s"] if m["time_to_cover_all_s"] is not None else np.nan for m in metrics]
    capt = [m["capt_makespan_s"] for m in metrics]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(7, 0.45 * len(names)), 4))
    ax.bar(x - 0.2, capt, width=0.4, label="CAPT (centralised)", color="0.6")
    ax.bar(x + 0.2, gpg, width=0.4, label="GPG (decentralised)", color="tab:blue")
    never = [i for i, value in enumerate(gpg) if np.isnan(value)]
    if never:
        ax.scatter(np.array(never) + 0.2, [0.5] * len(never), marker="x", color="tab:red",
                   label="not all covered (final coverage written above)")
        for i in never:
            ax.annotate(f"{metrics[i]['final_coverage']:.2f}", (i + 0.2, 0.5), xytext=(0, 6), textcoords="offset points",
                        ha="center", fontsize=7, color="tab:red")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("time to cover all goals [s]")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def read_training_log(path: Path) -> dict[str, np.ndarray]:
    """Columns of a training_log.csv as float arrays (empty cells are NaN)."""
    with open(path) as handle:
        rows = list(csv.DictReader(handle))
    return {key: np.array([float(r[key]) if r[key] not in ("", None) else np.nan for r in rows]) for key in rows[0]} if rows else {}


def plot_training_curves(logs: dict[str, Path], path: Path) -> Path:
    """Mean reward and deterministic validation coverage vs wall time, one line per run (Fig. 2)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, log_path in logs.items():
        log = read_training_log(Path(log_path))
        if not log:
            continue
        minutes = log["wall_time_s"] / 60
        window = max(1, len(minutes) // 50)
        smooth = np.convolve(log["mean_reward"], np.ones(window) / window, mode="same")
        top.plot(minutes, smooth, label=name)
        seen = ~np.isnan(log["eval_coverage"])
        bottom.plot(minutes[seen], log["eval_coverage"][seen], marker=".", label=name)
    top.set_ylabel("mean reward per step")
    top.grid(alpha=0.3)
    top.legend(fontsize=8)
    bottom.set_ylabel("validation coverage")
    bottom.set_xlabel("wall time [min]")
    bottom.set_ylim(0, 1.02)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_latency(latencies: dict[int, np.ndarray], path: Path) -> Path:
    """Per-robot step latency (s, from pose arrival to command) as box plots, robots on the x axis."""
    robots = sorted(latencies)
    fig, ax = plt.subplots(figsize=(max(6, min(16, 0.12 * len(robots) + 4)), 4))
    ax.boxplot([latencies[r] * 1e3 for r in robots], positions=np.arange(len(robots)), widths=0.6,
               showfliers=False)
    step = max(1, len(robots) // 20)
    ax.set_xticks(np.arange(0, len(robots), step), [str(r) for r in robots[::step]])
    ax.set_xlabel("robot")
    ax.set_ylabel("step latency [ms]")
    ax.set_title("per-robot step latency (observation, exchange rounds, filter, shield)")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
