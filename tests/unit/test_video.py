"""The grasp video: an H.264 MP4 with one frame per 1/fps of simulated time, decodable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ipc_core.loop.runner import InProcessRunner
from ipc_core.loop.scenario import PoseStep, Scenario
from ipc_core.report.video import render_video


def test_video_of_a_short_run(tmp_path: Path) -> None:
    import imageio_ffmpeg

    runner = InProcessRunner(config_overrides={"mode": "ipc_if"})
    rec = runner.run(Scenario("v", 0.4, (PoseStep(0.05, rotation=(0.0, 0.0, 0.3)),)))
    info = render_video(runner.sim.xml, rec.arrays, tmp_path / "v.mp4", fps=20.0,
                        width=320, height=240)
    duration = rec["t"][-1] - rec["t"][0]
    assert info.frames == int(duration * 20.0) + 1
    assert 0 < info.size_bytes == (tmp_path / "v.mp4").stat().st_size < 1_000_000
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "v.mp4"))
    meta = next(reader)
    assert tuple(meta["size"]) == (320, 240)
    frames = [np.frombuffer(f, np.uint8).reshape(240, 320, 3) for f in reader]
    assert len(frames) == info.frames
    # the hand turns the object: the last frame is not the first
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5


def test_video_names_a_missing_key(tmp_path: Path) -> None:
    runner = InProcessRunner()
    rec = runner.run(Scenario("v", 0.01))
    arrays = {k: v for k, v in rec.arrays.items() if k != "desired_quat"}
    with pytest.raises(KeyError, match="desired_quat"):
        render_video(runner.sim.xml, arrays, tmp_path / "v.mp4")
