"""Matplotlib figures of a run (object position, orientation, wrenches, internal forces).

The axes carry the model's units (:class:`PlotUnits`, from the hand description): the
thesis hand is in thesis length units, the SI hands in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

if TYPE_CHECKING:
    from ..model.hand_description import HandDescription

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class PlotUnits:
    """Unit labels of a model's quantities (without brackets).

    Attributes:
        length: a model length (``m``, ``thesis length unit``).
        force: a force (N).
        torque: a moment or joint torque (N times the length unit: ``N m``).
    """

    length: str
    force: str = "N"
    torque: str = ""

    def __post_init__(self) -> None:
        if not self.torque:
            object.__setattr__(self, "torque", f"{self.force} {self.length}")

    @classmethod
    def of(cls, hand: HandDescription) -> PlotUnits:
        """The units of ``hand``'s model (its ``length_unit_name``)."""
        return cls(length=hand.length_unit_name)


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


def plot_run(rec: dict[str, NDArray[np.float64]], out_dir: Path, prefix: str, *,
             units: PlotUnits) -> list[Path]:
    """The standard figures of a run: object position and orientation, f_o, m_o, internal
    forces, joint torques, labelled in ``units`` (:meth:`PlotUnits.of` the run's hand).
    Returns the written PNG paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t = rec["t"]
    written = [
        plot_series(out_dir / f"{prefix}_object_position.png", t, rec["object_pos"], AXES,
                    "object position (dashed: desired virtual frame)", f"[{units.length}]",
                    reference=rec["desired_pos"] - rec["desired_pos"][0] + rec["object_pos"][0]),
        plot_series(out_dir / f"{prefix}_object_orientation.png", t, rec["object_quat"][:, 1:],
                    AXES, "object quaternion vector", "[-]"),
        plot_series(out_dir / f"{prefix}_impedance_force.png", t, rec["force"], AXES,
                    "impedance force f_o", f"[{units.force}]"),
        plot_series(out_dir / f"{prefix}_impedance_torque.png", t, rec["torque"], AXES,
                    "impedance torque m_o", f"[{units.torque}]"),
        plot_series(out_dir / f"{prefix}_internal_forces.png", t, rec["internal"],
                    tuple(f"finger {i + 1}" for i in range(rec["internal"].shape[1])),
                    "internal forces", f"[{units.force}]"),
        plot_series(out_dir / f"{prefix}_joint_torques.png", t, rec["tau"],
                    tuple(f"tau {i}" for i in range(rec["tau"].shape[1])), "joint torques",
                    f"[{units.torque}]"),
    ]
    return written
