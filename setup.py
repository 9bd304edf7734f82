"""ament_python build of fsp_ros: executables go to lib/fsp_ros so `ros2 run` finds them."""

import runpy
from glob import glob
from xml.etree import ElementTree

from setuptools import find_packages, setup

PACKAGE = "fsp_ros"
#: The executables, from the one list in fsp_ros/nodes/__init__.py (which imports nothing).
EXECUTABLES = runpy.run_path(f"{PACKAGE}/nodes/__init__.py")["EXECUTABLES"]
#: The version, from package.xml (the one place it is written).
VERSION = ElementTree.parse("package.xml").getroot().findtext("version", "").strip()

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml") + glob("config/*.rviz")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="fsp_ros maintainers",
    maintainer_email="maintainers@fsp-ros.org",
    description="Kinematics, piezo compensation and ROS 2 nodes for a flexible Stewart platform",
    license="Apache-2.0",
    # each through fsp_ros/nodes/start.py, which imports the node's module when called
    entry_points={"console_scripts": [f"{name} = {PACKAGE}.nodes.start:{name}" for name in EXECUTABLES]},
)
