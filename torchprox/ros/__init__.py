"""ROS input and output: what a ROS 2 navigation stack loads without torchprox (docs/deploy.md).

:func:`export_ros` writes a scenario's social costs as nav2_map_server maps, a Nav2 parameter file
for a costmap layer fed by the ONNX model, and the ROS 2 node that publishes it
(``STEM_social_map_node.py``). The ROS ``social_navigation_layers`` proxemic layer, a cost model,
lives with the models: :mod:`torchprox.proxemic_layer`.
"""

from .export import (
    FREE_THRESH,
    MAP_MODE,
    MAX_SOCIAL_COST,
    OCCUPIED_THRESH,
    SOCIAL_MAP_TOPIC,
    export_ros,
    map_yaml,
    nav2_costs_from_pgm,
    nav2_layer_params,
    obstacle_image,
    read_pgm,
    ros_cost_image,
    ros_export_names,
    write_pgm,
)

__all__ = [
    "FREE_THRESH",
    "MAP_MODE",
    "MAX_SOCIAL_COST",
    "OCCUPIED_THRESH",
    "SOCIAL_MAP_TOPIC",
    "export_ros",
    "map_yaml",
    "nav2_costs_from_pgm",
    "nav2_layer_params",
    "obstacle_image",
    "read_pgm",
    "ros_cost_image",
    "ros_export_names",
    "write_pgm",
]
