"""Packaging of the ROS 2 node package hand_sim_pkg (ament_python)."""

from glob import glob

from setuptools import setup

package_name = "hand_sim_pkg"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", sorted(glob("config/*.yaml"))),
        (f"share/{package_name}/rviz", sorted(glob("rviz/*.rviz"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IPC maintainers",
    maintainer_email="maintainer@example.com",
    description=(
        "MuJoCo simulation of the hand and the grasped object: publishes joint states, "
        "contacts, object pose and /clock; consumes effort commands and external "
        "wrenches."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "hand_sim = hand_sim_pkg.hand_sim_node:main",
        ],
    },
)
