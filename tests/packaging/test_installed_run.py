"""An INSTALLED executable (colcon install in a tmp dir) starts and publishes its topic."""

from __future__ import annotations

import glob
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.packaging, pytest.mark.graph]
REPO = Path(__file__).resolve().parents[2]


def test_installed_hand_sim_publishes_joint_states(tmp_path: Path) -> None:
    colcon = REPO / ".venv" / "bin" / "colcon"
    if not colcon.exists():
        colcon = Path(shutil.which("colcon") or "colcon")
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["COLCON_HOME"] = str(tmp_path / "colcon_home")
    build = subprocess.run(
        [str(colcon), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(REPO),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
         "--event-handlers",
         "console_direct-"], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=150)
    assert build.returncode == 0, build.stdout + build.stderr
    install = tmp_path / "install"
    exe = install / "hand_sim_pkg" / "lib" / "hand_sim_pkg" / "hand_sim"
    assert exe.exists()
    # the install's setup environment (what `source install/setup.bash` provides)
    run_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    site = sorted(glob.glob(str(install / "*" / "lib" / "python3.11" / "site-packages")))
    venv_site = glob.glob(str(Path(sys.executable).parents[1] / "lib" / "python3.11" /
                              "site-packages"))
    run_env["PYTHONPATH"] = os.pathsep.join(site + venv_site)
    run_env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        str(install / p) for p in ("hand_sim_pkg", "ipc_core"))
    run_env["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 13) % 100)
    run_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cfg = install / "hand_sim_pkg" / "share" / "hand_sim_pkg" / "config" / "hand_sim.yaml"
    assert cfg.exists()
    proc = subprocess.Popen([sys.executable, str(exe), "--ros-args", "--params-file", str(cfg)],
                            env=run_env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    probe = (
        "import rclpy, time\n"
        "from sensor_msgs.msg import JointState\n"
        "rclpy.init(); n = rclpy.create_node('probe'); got = []\n"
        "n.create_subscription(JointState, '/joint_states', got.append, 10)\n"
        "end = time.time() + 30\n"
        "while not got and time.time() < end: rclpy.spin_once(n, timeout_sec=0.1)\n"
        "print('GOT', len(got[0].position) if got else 0)\n")
    try:
        out = subprocess.run([sys.executable, "-c", probe], env=run_env, capture_output=True,
                             text=True, timeout=60)
        assert "GOT 16" in out.stdout, out.stdout + out.stderr
        # it was the installed module that ran, not the source tree
        assert str(REPO / "hand_sim_pkg") not in run_env["PYTHONPATH"]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
