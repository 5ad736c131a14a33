"""RViz markers of one ``ipc_controller`` tick (a MarkerArray, built every ``markers_every``
ticks while subscribed: it costs milliseconds of Python)."""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray


def markers(ns: int, out: Any, nrm: Any, tips: np.ndarray, length_unit: float,
            springs: bool) -> MarkerArray:
    """Virtual frame axes, springs / normal forces, contact normals, friction cones.

    Args:
        ns: the stamp [ns].
        out: the tick's ControlOutput.
        nrm: the normals cloud the tick used (points, normals, valid), or None.
        tips: fingertip positions (N, 3).
        length_unit: the hand's length unit (marker sizes).
        springs: draw the connection springs (IPC) instead of the normal forces.
    """
    arr = MarkerArray()
    sec, nsec = divmod(ns, 1_000_000_000)
    scale = 0.3 * length_unit

    def marker(ns_name: str, mid: int, mtype: int, rgba: tuple[float, ...]) -> Marker:
        mk = Marker()
        mk.header.frame_id = "world"
        mk.header.stamp.sec, mk.header.stamp.nanosec = sec, nsec
        mk.ns, mk.id, mk.type, mk.action = ns_name, mid, mtype, Marker.ADD
        mk.pose.orientation.w = 1.0
        mk.scale.x = 0.02 * length_unit
        mk.scale.y = 0.04 * length_unit
        mk.scale.z = 0.04 * length_unit
        mk.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        return mk

    def pt(v: np.ndarray) -> Point:
        return Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    x, rot = out.frame_pos, out.frame_rot
    for k, rgba in enumerate(((1.0, 0, 0, 1.0), (0, 1.0, 0, 1.0), (0, 0, 1.0, 1.0))):
        mk = marker("virtual_frame", k, Marker.ARROW, rgba)
        mk.points = [pt(x), pt(x + scale * rot[:, k])]
        arr.markers.append(mk)
    internal = np.asarray(out.internal, dtype=float)
    fmax = max(float(np.max(np.abs(internal))), 1e-9)
    if nrm is None or springs:
        mk = marker("springs", 0, Marker.LINE_LIST, (1.0, 0.6, 0.0, 1.0))
        mk.points = [pt(v) for i in range(len(tips)) for v in (x, tips[i])]
        arr.markers.append(mk)
    else:
        pts, nr = nrm[0], nrm[1]
        for i in range(len(pts)):
            mk = marker("normal_forces", i, Marker.ARROW, (1.0, 0.6, 0.0, 1.0))
            mk.points = [pt(pts[i]), pt(pts[i] - scale * internal[i] / fmax * nr[i])]
            arr.markers.append(mk)
    if nrm is not None:
        pts, nr = nrm[0], nrm[1]
        for i in range(len(pts)):
            mk = marker("contact_normals", i, Marker.ARROW, (0.2, 0.4, 1.0, 1.0))
            mk.points = [pt(pts[i]), pt(pts[i] + scale * nr[i])]
            arr.markers.append(mk)
            # friction cone (mu = 1 by default): a line list of 8 generators
            cone = marker("friction_cones", i, Marker.LINE_LIST, (0.5, 0.5, 0.5, 0.6))
            n_in = -nr[i]
            t1 = np.cross(n_in, [1.0, 0, 0] if abs(n_in[0]) < 0.9 else [0, 1.0, 0])
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(n_in, t1)
            cone.points = []
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                g = n_in + np.cos(a) * t1 + np.sin(a) * t2
                cone.points += [pt(pts[i]), pt(pts[i] - 0.5 * scale * g / np.linalg.norm(g))]
            arr.markers.append(cone)
    return arr
