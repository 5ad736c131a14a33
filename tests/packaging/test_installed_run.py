"""INSTALLED executables (colcon install in a tmp dir) run from the install, not the sources.

hand_sim starts and publishes its topic; the installed launcher (``ros2 run ipc_bringup
ipc_launch``) runs a short graph of the installed nodes with their installed parameter files.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.packaging, pytest.mark.graph]
REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("ipc_core", "ipc_ros_common", "hand_sim_pkg", "surface_normals_pkg",
            "disturbance_pkg", "ipc_controller_pkg", "ipc_bringup")


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One colcon build and install of the repository into a temporary directory."""
    root = tmp_path_factory.mktemp("installed")
    colcon = REPO / ".venv" / "bin" / "colcon"
    if not colcon.exists():
        colcon = Path(shutil.which("colcon") or "colcon")
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["COLCON_HOME"] = str(root / "colcon_home")
    build = subprocess.run(
        [str(colcon), "--log-base", str(root / "log"), "build", "--base-paths", str(REPO),
         "--build-base", str(root / "build"), "--install-base", str(root / "install"),
         "--event-handlers",
         "console_direct-"], cwd=root, env=env, capture_output=True, text=True,
        timeout=240)
    assert build.returncode == 0, build.stdout + build.stderr
    return root / "install"


def _install_env(install: Path, domain_salt: int) -> dict[str, str]:
    """The install's setup environment (what `source install/setup.bash` provides)."""
    run_env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    site = sorted(glob.glob(str(install / "*" / "lib" / "python3.11" / "site-packages")))
    venv_site = glob.glob(str(Path(sys.executable).parents[1] / "lib" / "python3.11" /
                              "site-packages"))
    run_env["PYTHONPATH"] = os.pathsep.join(site + venv_site)
    run_env["AMENT_PREFIX_PATH"] = os.pathsep.join(str(install / p) for p in PACKAGES)
    run_env["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 13 + domain_salt) % 100)
    run_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return run_env


def test_installed_hand_sim_publishes_joint_states(install: Path, tmp_path: Path) -> None:
    exe = install / "hand_sim_pkg" / "lib" / "hand_sim_pkg" / "hand_sim"
    assert exe.exists()
    run_env = _install_env(install, 0)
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


def test_installed_launcher_runs_the_installed_graph(install: Path, tmp_path: Path) -> None:
    run_env = _install_env(install, 1)
    # what the installed launcher resolves: its own modules, the nodes' modules and their
    # parameter files, all from the install
    where = (
        "import importlib.util, json\n"
        "import ipc_bringup\n"
        "from ipc_bringup.graph import NODES, node_config\n"
        "print(json.dumps({'ipc_bringup': ipc_bringup.__file__,\n"
        "  **{n: [importlib.util.find_spec(m).origin, node_config(n)]\n"
        "     for n, (m, _) in NODES.items()}}))\n")
    out = subprocess.run([sys.executable, "-c", where], env=run_env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    resolved = json.loads(out.stdout.strip().splitlines()[-1])
    for name, paths in resolved.items():
        for path in [paths] if isinstance(paths, str) else paths:
            assert Path(path).is_relative_to(install), (name, path)
    exe = install / "ipc_bringup" / "lib" / "ipc_bringup" / "ipc_launch"
    run = subprocess.run([str(exe), "--scenario", "hold", "--duration", "0.05", "--quiet",
                          "--timeout", "180"], env=run_env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "status: done" in run.stdout, run.stdout
