"""The passivity-based object-level impedance controller: IPC and IPC-IF (sections 3.3-3.4).

One call of :meth:`IpcController.compute` is a full control tick::

    tau = -D(theta) theta_dot - dV/dtheta + g(theta) + N(theta) tau_N   (3.47, 3.73)
          [+ J_H^T n (I - G^+ G) f_s  for IPC-IF, replacing the connection springs]
          [+ J_xo^T f_g + J_o,r^T m_g for gravity compensation]

with the damping designed from the generalized inertia (3.87-3.99) and the null-space coupling
projected by the dynamically consistent N = I - J^T Lambda J M^-1 (3.81-3.83).

The law has one specification and one compiled implementation:

* :func:`ipc_core.control.tick_spec.control_tick`, numpy, composed of the public building
  blocks (virtual frame, potentials, internal forces); it defines every result, error and
  fallback;
* :func:`ipc_core.control.tick_kernel.tick_full`, numba, the same law in one compiled call
  (the hand model through MuJoCo's C API included), held to the specification within 1e-9
  relative on the torques by ``tests/unit/test_tick_spec.py``.

:meth:`IpcController.compute` runs the kernel when it is available (numba imports, MuJoCo's
library is found, ``IPC_CORE_NO_JIT`` unset or "0" when the controller is constructed) and
the specification otherwise, and also whenever the kernel returns a status other than OK
(a degenerate case), so that the specification raises or handles it. This class adds what
lies around one tick: the prepared constants of the current configuration, the desired pose
and the IPC-IF normals held from the last tick that had them.

To change the control law, change the specification first (its building blocks keep their
own tests), then the kernel, until ``tests/unit/test_tick_spec.py`` passes again.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..jit import load_kernel
from ..model.hand_description import HandDescription
from ..model.hand_model import HandModel
from ..model.rotations import quat_to_mat
from .controller_config import ControllerConfig, check_coupling
from .tick_spec import ControlOutput, TickParams, contact_offsets, control_tick
from .virtual_frame import virtual_frame

if TYPE_CHECKING:  # (tick_kernel needs numba: imported through load_kernel)
    from .tick_kernel import CompiledTick

__all__ = ["ControlOutput", "IpcController"]


class IpcController:
    """IPC / IPC-IF for a hand described by a :class:`HandDescription`.

    Args:
        hand: the hand; its number of fingers must equal ``config.n_fingers``.
        config: gains and switches.
    """

    def __init__(self, hand: HandDescription, config: ControllerConfig) -> None:
        if config.n_fingers != hand.n_fingers:
            raise ConfigError(f"ControllerConfig.n_fingers = {config.n_fingers}: must be "
                              f"{hand.n_fingers}, the number of fingers of hand {hand.name!r}")
        check_coupling(hand, config.coupling)
        self.hand = hand
        self.model = HandModel(hand)
        self.n = hand.n_fingers
        self.pairs = hand.frame_pairs
        self.config = config
        self.pos_des = np.zeros(3)
        self.rot_des = np.eye(3)
        self._last_normals: NDArray[np.float64] | None = None
        self._last_points: NDArray[np.float64] | None = None
        self._params_of: ControllerConfig | None = None
        self._params = self._prepare(config)
        # the compiled tick (None: the specification runs every tick); see tick_kernel.py
        module = load_kernel("control.tick_kernel")
        self._kernel: CompiledTick | None = (None if module is None
                                             else module.CompiledTick(self.model, self._params))

    @property
    def tick_path(self) -> str:
        """'numba' when compute() runs the compiled kernel, 'python' otherwise."""
        return "python" if self._kernel is None else "numba"

    def warm_up(self, q: NDArray[np.float64] | None = None) -> float:
        """Run ticks on an initial configuration so that the compiled kernel is loaded
        (or compiled, the first time on a machine) before the first real state.

        Args:
            q: joint angles (4N,); default the initial grasp of the default object
                (:func:`ipc_core.model.grasp.solve_initial_grasp`), or q = 0 if that fails.

        Runs the spring tick, and for IPC-IF also the tick with normals; the controller's
        held normals and set-point are restored afterwards. Returns the wall time [s].
        """
        t0 = time.perf_counter()
        saved = (self._last_normals, self._last_points, self.pos_des, self.rot_des)
        try:
            if q is None:
                try:
                    from ..model.grasp import solve_initial_grasp
                    from ..model.objects import ObjectSpec
                    q = solve_initial_grasp(self.hand, ObjectSpec()).q
                except Exception:  # noqa: BLE001 - any configuration loads the kernel
                    q = np.zeros(self.model.nv)
            q = np.array(q, dtype=float).reshape(-1)
            qd = np.zeros(self.model.nv)
            try:
                self.model.update(q)
                tips = self.model.tips.copy()
                pos, rot = self.current_frame(q)
                self.pos_des, self.rot_des = pos, rot
                normals = tips - pos
                normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-12)[:, None]
                self.reset()
                self.compute(q, qd)  # springs (IPC or IPC-IF without normals)
                if self.config.mode == "ipc_if":
                    self.compute(q, qd, normals, tips)
            except (FloatingPointError, ValueError, ZeroDivisionError,
                    np.linalg.LinAlgError):
                pass  # a degenerate initial configuration: the kernel is loaded anyway
        finally:
            self._last_normals, self._last_points, self.pos_des, self.rot_des = saved
        return time.perf_counter() - t0

    # -- set-points and gains ---------------------------------------------------------------
    def set_config(self, config: ControllerConfig) -> None:
        """Swap gains at run time (already validated by construction)."""
        if config.n_fingers != self.n:
            raise ConfigError(f"ControllerConfig.n_fingers = {config.n_fingers}: must be "
                              f"{self.n}")
        check_coupling(self.hand, config.coupling)
        self.config = config

    def set_desired(self, pos: NDArray[np.float64], quat: NDArray[np.float64]) -> None:
        """Desired virtual-frame pose: position (3,) and quaternion (w, x, y, z)."""
        self.pos_des = np.asarray(pos, dtype=float).copy()
        self.rot_des = quat_to_mat(quat)

    def current_frame(self, q: NDArray[np.float64],
                      normals_out: NDArray[np.float64] | None = None
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Virtual frame (x_o, R_o) at joint angles q, e.g. to hold the current pose.

        Pass the contact normals that :meth:`compute` will get, so that with contact-point
        kinematics (IPC-IF) the frame is built from the same points as in the control law.
        """
        params = self._params if self._params_of is self.config else self._prepare(self.config)
        normals = None if normals_out is None else np.asarray(normals_out, dtype=float)
        self.model.update(q, offsets=contact_offsets(params, normals))
        vf = virtual_frame(self.model.tips, self.pairs)
        return vf.pos.copy(), vf.rot.copy()

    def reset(self) -> None:
        """Forget the held normals (after a simulator reset or a re-grasp)."""
        self._last_normals = None
        self._last_points = None

    # -- the control law --------------------------------------------------------------------
    def compute(self, q: NDArray[np.float64], qd: NDArray[np.float64],
                normals_out: NDArray[np.float64] | None = None,
                contact_points: NDArray[np.float64] | None = None) -> ControlOutput:
        """One control tick.

        Args:
            q: joint angles (4N,) [rad].
            qd: joint velocities (4N,) [rad/s].
            normals_out: outward surface normals at the contacts (N, 3), or None: IPC-IF
                then uses the normals of the last tick that had them, or the springs
                (``fallback='ipc'``) when there were none since :meth:`reset`.
            contact_points: contact positions (N, 3) for the IPC-IF lever arms, or None to
                use the fingertips.

        Returns:
            The :class:`ControlOutput` of this tick.
        """
        params = self._params if self._params_of is self.config else self._prepare(self.config)
        if params.if_mode and normals_out is not None:
            self._last_normals = np.asarray(normals_out, dtype=float)
            self._last_points = (None if contact_points is None
                                 else np.asarray(contact_points, dtype=float))
        normals, points = self._last_normals, self._last_points
        if not params.if_mode:
            normals = points = None
        if self._kernel is not None:
            status, out = self._kernel.run(q, qd, self.pos_des, self.rot_des, normals,
                                             points)
            if out is not None:
                return out
            # any other status: a case the specification decides (it raises or handles it)
        return control_tick(self.model, params, q, qd, self.pos_des, self.rot_des, normals,
                            points)

    def _prepare(self, cfg: ControllerConfig) -> TickParams:
        """The tick constants of ``cfg`` (rebuilt whenever ``config`` is replaced)."""
        self._params = TickParams.from_config(cfg, self.hand.tip_radius, self.pairs)
        self._params_of = cfg
        kernel = getattr(self, "_kernel", None)  # (None while __init__ runs)
        if kernel is not None:
            kernel.set_params(self._params)
        return self._params
