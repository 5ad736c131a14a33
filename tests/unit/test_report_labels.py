"""Plot axes carry the model's units; progress lines of the long scripts."""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path

import matplotlib.axes
import numpy as np
import pytest

from ipc_core.errors import ConfigError
from ipc_core.model.hand_description import HandDescription, dlr_hand2, thesis_hand
from ipc_core.report.plots import PlotUnits, plot_run
from ipc_core.report.progress import PhaseLog


def _recording(n: int = 5, fingers: int = 4, joints: int = 16) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 0.01, n)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return {"t": t, "object_pos": np.zeros((n, 3)), "desired_pos": np.zeros((n, 3)),
            "object_quat": quat, "force": np.zeros((n, 3)), "torque": np.zeros((n, 3)),
            "internal": np.zeros((n, fingers)), "tau": np.zeros((n, joints))}


def _ylabels(monkeypatch: pytest.MonkeyPatch, hand: HandDescription, out: Path) -> list[str]:
    labels: list[str] = []
    original = matplotlib.axes.Axes.set_ylabel

    def spy(self: matplotlib.axes.Axes, label: str, *a: object, **k: object) -> object:
        labels.append(label)
        return original(self, label, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "set_ylabel", spy)
    paths = plot_run(_recording(), out, "run", units=PlotUnits.of(hand))
    assert len(paths) == len(labels) == 6 and all(p.is_file() for p in paths)
    return labels


@pytest.mark.parametrize(("hand", "length", "torque"), [
    (thesis_hand(), "[thesis length unit]", "[N thesis length unit]"),
    (dlr_hand2(), "[m]", "[N m]")], ids=["thesis", "dlr_hand2"])
def test_plot_axes_carry_the_hand_units(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                        hand: HandDescription, length: str,
                                        torque: str) -> None:
    labels = _ylabels(monkeypatch, hand, tmp_path)
    # position, orientation, force, torque, internal forces, joint torques
    assert labels == [length, "[-]", "[N]", torque, "[N]", torque]


def test_thesis_plots_never_say_metres(monkeypatch: pytest.MonkeyPatch,
                                       tmp_path: Path) -> None:
    labels = _ylabels(monkeypatch, thesis_hand(), tmp_path)
    assert not any("[m]" in lb or " m]" in lb for lb in labels), labels


def test_length_unit_name_is_validated() -> None:
    with pytest.raises(ConfigError, match="length_unit_name"):
        replace(thesis_hand(), length_unit_name=" ")


def test_phase_log_lines_with_elapsed_time() -> None:
    now = [10.0]
    out = io.StringIO()
    log = PhaseLog("bench", stream=out, clock=lambda: now[0])
    with log.phase("ticks"):
        now[0] = 12.5
    now[0] = 13.0
    log.line("end")
    assert out.getvalue().splitlines() == [
        "[bench     0.0 s] ticks ...",
        "[bench     2.5 s] ticks done (2.5 s)",
        "[bench     3.0 s] end"]
