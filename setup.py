"""ament_python build of fsp_ros: executables go to lib/fsp_ros so `ros2 run` finds them."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fsp_ros"
NODES = {
    "ik_node": "fsp_ros.nodes.ik_node:main",
    "fk_node": "fsp_ros.nodes.fk_node:main",
    "load_simulator": "fsp_ros.nodes.load_simulator:main",
    "saturation_monitor": "fsp_ros.nodes.saturation_monitor:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="fsp_ros maintainers",
    maintainer_email="maintainers@fsp-ros.org",
    description="Kinematics, piezo compensation and ROS 2 nodes for a flexible Stewart platform",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in NODES.items()]},
)
