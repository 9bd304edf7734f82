"""The rclpy nodes: one node class per module, a ``main()`` each.

This file imports nothing, so ``setup.py`` can read :data:`NODES` without ROS installed.
"""

#: executable name -> entry point; the one list of the package's nodes.
NODES = {
    "ik_node": "fsp_ros.nodes.ik_node:main",
    "fk_node": "fsp_ros.nodes.fk_node:main",
    "load_simulator": "fsp_ros.nodes.load_simulator:main",
    "saturation_monitor": "fsp_ros.nodes.saturation_monitor:main",
    "platform_visualizer": "fsp_ros.nodes.platform_visualizer:main",
}
#: The node executables, in start-up order.
NODE_EXECUTABLES = tuple(NODES)
