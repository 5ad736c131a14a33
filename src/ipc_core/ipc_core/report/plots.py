"""Matplotlib figures of a run (object position, orientation, wrenches, internal forces)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

AXES = ("x", "y", "z")


def _series(ax: plt.Axes, t: NDArray[np.float64], values: NDArray[np.float64],
            labels: tuple[str, ...], title: str, unit: str) -> None:
    for k in range(values.shape[1]):
        ax.plot(t, values[:, k], label=labels[k] if k < len(labels) else str(k))
    ax.set_title(title)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(unit)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def plot_series(path: Path, t: NDArray[np.float64], values: NDArray[np.float64],
                labels: tuple[str, ...], title: str, unit: str,
                reference: NDArray[np.float64] | None = None) -> Path:
    """One figure with one line per column of ``values`` (and dashed references)."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _series(ax, t, values, labels, title, unit)
    if reference is not None:
        ax.set_prop_cycle(None)
        for k in range(reference.shape[1]):
            ax.plot(t, reference[:, k], "--", linewidth=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_run(rec: dict[str, NDArray[np.float64]], out_dir: Path, prefix: str) -> list[Path]:
    """The standard figures of a run: object position and orientation, f_o, m_o, internal
    forces, joint torques. Returns the written PNG paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t = rec["t"]
    written = [
        plot_series(out_dir / f"{prefix}_object_position.png", t, rec["object_pos"], AXES,
                    "object position (dashed: desired virtual frame)", "[m]",
                    reference=rec["desired_pos"] - rec["desired_pos"][0] + rec["object_pos"][0]),
        plot_series(out_dir / f"{prefix}_object_orientation.png", t, rec["object_quat"][:, 1:],
                    AXES, "object quaternion vector", "[-]"),
        plot_series(out_dir / f"{prefix}_impedance_force.png", t, rec["force"], AXES,
                    "impedance force f_o", "[N]"),
        plot_series(out_dir / f"{prefix}_impedance_torque.png", t, rec["torque"], AXES,
                    "impedance torque m_o", "[N m]"),
        plot_series(out_dir / f"{prefix}_internal_forces.png", t, rec["internal"],
                    tuple(f"finger {i + 1}" for i in range(rec["internal"].shape[1])),
                    "internal forces", "[N]"),
        plot_series(out_dir / f"{prefix}_joint_torques.png", t, rec["tau"],
                    tuple(f"tau {i}" for i in range(rec["tau"].shape[1])), "joint torques",
                    "[N m]"),
    ]
    return written
