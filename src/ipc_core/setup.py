"""Packaging of the ipc_core library (ament_python, buildable with colcon or pip)."""

from setuptools import find_packages, setup

package_name = "ipc_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, f"{package_name}.*"]),
    # Non-Python resources shipped inside the package: the hand files and their models
    # (ipc_core/hands/<name>/<name>.yaml + the MJCF they name).
    package_data={package_name: ["**/*.xml", "**/*.yaml", "**/*.urdf", "**/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy", "mujoco", "PyYAML"],
    python_requires=">=3.10",
    zip_safe=False,
    maintainer="IPC maintainers",
    maintainer_email="maintainer@example.com",
    description="Object-level impedance control of a multi-finger hand (numpy + MuJoCo core).",
    license="Apache-2.0",
)
