"""Packaging of the ROS 2 node package surface_normals_pkg (ament_python)."""

from glob import glob

from setuptools import setup

package_name = "surface_normals_pkg"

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
        "Extracts the contact surface normals n_i of the fingertips on the object from "
        "the simulated contacts."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "surface_normals = surface_normals_pkg.surface_normals_node:main",
        ],
    },
)
