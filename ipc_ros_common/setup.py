"""Packaging of ipc_ros_common (ament_python): what the four nodes share."""

from setuptools import setup

package_name = "ipc_ros_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IPC maintainers",
    maintainer_email="maintainer@example.com",
    description="Process entry point, spin loop and parameter descriptors of the IPC nodes.",
    license="Apache-2.0",
)
