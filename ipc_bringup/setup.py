"""Packaging of ipc_bringup (ament_python): the launcher of the node graph and its tools."""

from glob import glob

from setuptools import setup

package_name = "ipc_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", sorted(glob("config/*.yaml") + glob("config/*.xml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IPC maintainers",
    maintainer_email="maintainer@example.com",
    description=(
        "Launcher of the IPC node graph (start, stop, lockstep handshake), its rosbag2 "
        "recorder and bag reader, the lockstep benchmark and the ROS backend of the "
        "experiments."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ipc_launch = ipc_bringup.cli:main",
            "ipc_dds_round_trip = ipc_bringup.dds_round_trip:main",
        ],
    },
)
