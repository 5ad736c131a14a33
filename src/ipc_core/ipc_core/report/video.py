"""An MP4 of a recorded grasp, rendered offscreen with MuJoCo.

Each frame poses the simulation model at a recorded sample (hand joints, object pose) and
draws on top of it:

* the virtual object frame H_o (solid axes) and the desired frame (translucent axes);
* the contact forces on the object as arrows ending at the contact points, re-solved by MuJoCo
  at the recorded configuration and joint torques with zero velocity (the recording holds
  per-finger internal forces, not the contact force vectors: the arrows show direction
  and size, they are not the recorded values).

The object is drawn translucent so that the frames inside it show. The camera is fixed
for the whole video (framed on the first sample), so the motion is seen against a still
background. Frames are encoded with H.264 by the ffmpeg that the ``imageio-ffmpeg`` wheel
ships; a few seconds at 480 x 352 take a few tens of kB.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .render import add_frame_axes, ensure_offscreen_gl, grasp_camera

REQUIRED_KEYS = ("t", "q", "object_pos", "object_quat", "frame_pos", "frame_quat",
                 "desired_pos", "desired_quat")


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`render_video` wrote.

    Attributes:
        path: the MP4 file.
        frames: number of frames.
        fps: frames per second of the file.
        size_bytes: file size.
        seconds: simulated seconds shown.
    """

    path: Path
    frames: int
    fps: float
    size_bytes: int
    seconds: float


def _quat_mat(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    import mujoco

    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _add_arrow(scene: object, start: NDArray[np.float64], end: NDArray[np.float64],
               width: float, rgba: tuple[float, float, float, float]) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                        np.zeros(9), np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, start, end)
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1


def _contact_forces(model: object, data: object, object_geom: int
                    ) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """(point, force on the object) of every contact of the object, world frame."""
    import mujoco

    out = []
    wrench = np.zeros(6)
    for k in range(data.ncon):
        con = data.contact[k]
        if object_geom not in (con.geom1, con.geom2):
            continue
        mujoco.mj_contactForce(model, data, k, wrench)
        frame = np.asarray(con.frame).reshape(3, 3)
        force = frame.T @ wrench[:3]  # on geom2, from geom1
        if con.geom1 == object_geom:
            force = -force
        out.append((np.asarray(con.pos, dtype=float).copy(), force))
    return out


def render_video(xml: str, rec: Mapping[str, NDArray[np.float64]], path: str | Path, *,
                 fps: float = 25.0, speed: float = 1.0, width: int = 480, height: int = 352,
                 camera: str = "front", zoom: float = 1.05) -> VideoInfo:
    """Render ``rec`` on the simulation model ``xml`` into an MP4 at ``path``.

    Args:
        xml: the MJCF of the simulation (hand and object), e.g. ``HandSimulation.xml``.
        rec: recording arrays (:data:`REQUIRED_KEYS`; ``tau`` if present sets the joint
            torques for the contact-force arrows).
        path: output file (``.mp4``).
        fps: frame rate of the file.
        speed: simulated seconds per second of video.
        width, height: frame size [px]; multiples of 16 avoid a rescale by the encoder.
        camera: a view of :data:`ipc_core.report.render.VIEWS`.
        zoom: camera distance in bounding-box diagonals.

    Raises:
        KeyError: a required recording key is missing (named).
    """
    missing = [k for k in REQUIRED_KEYS if k not in rec]
    if missing:
        raise KeyError(f"render_video: the recording lacks {missing}")
    ensure_offscreen_gl()
    import imageio_ffmpeg
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    object_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    object_geom = int(np.flatnonzero(model.geom_bodyid == object_body)[0])
    radius = float(model.geom_rbound[object_geom])
    model.geom_rgba[object_geom, 3] = 0.4
    t = np.asarray(rec["t"], dtype=float).reshape(-1)
    n_frames = max(1, int((t[-1] - t[0]) / speed * fps) + 1)
    samples = np.searchsorted(t, t[0] + np.arange(n_frames) * speed / fps, side="left")
    samples = np.minimum(samples, t.size - 1)
    nq = np.asarray(rec["q"]).shape[1]

    def pose(k: int) -> None:
        data.qpos[:nq] = rec["q"][k]
        data.qpos[nq:nq + 3] = rec["object_pos"][k]
        data.qpos[nq + 3:nq + 7] = rec["object_quat"][k]
        data.qvel[:] = 0.0
        if "tau" in rec:
            data.ctrl[:] = rec["tau"][k]
        mujoco.mj_forward(model, data)

    pose(int(samples[0]))
    cam = grasp_camera(model, data, camera, zoom)
    first = _contact_forces(model, data, object_geom)
    peak = max([float(np.linalg.norm(f)) for _, f in first] + [1e-9])
    force_scale = 1.2 * radius / peak  # the first frame's largest force: 1.2 radii long
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps,
                                         codec="libx264", pix_fmt_out="yuv420p",
                                         quality=None, bitrate=None,
                                         output_params=["-crf", "30", "-preset", "slow"],
                                         macro_block_size=16)
    writer.send(None)
    renderer = mujoco.Renderer(model, height, width)
    try:
        for k in samples:
            pose(int(k))
            renderer.update_scene(data, camera=cam)
            scene = renderer.scene
            add_frame_axes(scene, np.asarray(rec["frame_pos"][k]),
                           _quat_mat(rec["frame_quat"][k]), 1.8 * radius, 0.04 * radius)
            add_frame_axes(scene, np.asarray(rec["desired_pos"][k]),
                           _quat_mat(rec["desired_quat"][k]), 2.2 * radius, 0.025 * radius,
                           alpha=0.35)
            for point, force in _contact_forces(model, data, object_geom):
                _add_arrow(scene, point - force_scale * force, point, 0.05 * radius,
                           (1.0, 0.85, 0.1, 1.0))
            writer.send(np.ascontiguousarray(renderer.render()))
    finally:
        renderer.close()
        writer.close()
    return VideoInfo(path=path, frames=int(n_frames), fps=float(fps),
                     size_bytes=path.stat().st_size, seconds=float(t[-1] - t[0]))
