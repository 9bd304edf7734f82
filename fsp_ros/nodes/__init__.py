"""The rclpy nodes: one node class per module, a ``main()`` each, and the control suite.

This file imports nothing, so ``setup.py`` can read :data:`EXECUTABLES` without ROS installed.
"""

#: node executable name (the node's own name) -> entry point; the one list of the package's nodes.
NODES = {
    "ik_node": "fsp_ros.nodes.ik_node:main",
    "fk_node": "fsp_ros.nodes.fk_node:main",
    "load_simulator": "fsp_ros.nodes.load_simulator:main",
    "saturation_monitor": "fsp_ros.nodes.saturation_monitor:main",
    "platform_visualizer": "fsp_ros.nodes.platform_visualizer:main",
}
#: The node executables, in start-up order.
NODE_EXECUTABLES = tuple(NODES)
#: The nodes of the control loop, in start-up order: what ``control_suite`` runs by default.
CONTROL_LOOP = ("ik_node", "load_simulator", "fk_node", "saturation_monitor")
#: Every executable the package installs: the nodes, and the suite that runs several in one process.
EXECUTABLES = {**NODES, "control_suite": "fsp_ros.nodes.control_suite:main"}
