"""Packaging of the ROS 2 node package ipc_controller_pkg (ament_python)."""

from glob import glob

from setuptools import setup

package_name = "ipc_controller_pkg"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", sorted(glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IPC maintainers",
    maintainer_email="maintainer@example.com",
    description=(
        "Object-level impedance controller (IPC / IPC-IF / gravity compensation) for a "
        "multi-finger hand."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ipc_controller = ipc_controller_pkg.ipc_controller_node:main",
        ],
    },
)
