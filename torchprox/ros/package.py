"""The ROS 2 package that ``torchprox export --format ros`` writes beside its flat files.

:func:`write_ros_package` makes ``torchprox_<stem>/``, an ``ament_python`` package a ROS 2 user
builds with ``colcon build`` (or installs with ``pip``) and starts with ``ros2 launch``:

* ``package.xml`` (format 3) with the nodes' run dependencies;
* ``setup.py`` and ``setup.cfg``: the two nodes as entry points (``social_map_node``,
  ``feedback_recorder_node``; ``setup.cfg`` puts them in ``lib/<package>``, where ``ros2 run``
  looks), and the data files under ``share/<package>``;
* ``<package>/social_map_node.py`` and ``<package>/feedback_recorder_node.py``: the nodes
  (executable as they are, too);
* ``launch/social_map.launch.py``: both nodes, the social-map node given the installed model
  and map by absolute path (so it runs from any working directory);
* ``config/nav2.yaml``: the Nav2 parameters of the export; ``data/``: the ONNX model and the maps.

onnxruntime, which the social-map node needs, has no rosdep key on most distributions: install
it with ``pip install onnxruntime`` (``package.xml`` says so in a comment).
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from ..errors import InvalidInputError
from ..io import atomic_write_text

__all__ = ["ros_package_name", "write_ros_package"]

#: The package's version (the torchprox release that wrote it).
PACKAGE_VERSION = "0.1.0"


def ros_package_name(stem: str) -> str:
    """``torchprox_<stem>`` with every character that a ROS package name may not hold (REP 144:
    lowercase letters, digits, underscores) made an underscore."""
    if not isinstance(stem, str) or not stem:
        raise InvalidInputError(f"stem must be a non-empty string, got {stem!r}")
    return "torchprox_" + re.sub(r"[^a-z0-9_]", "_", stem.lower())


def _package_xml(name: str, stem: str) -> str:
    return f"""<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>{name}</name>
  <version>{PACKAGE_VERSION}</version>
  <description>torchprox social costs of the model {stem} for Nav2: a social-map node (the ONNX model on detected
    people, an OccupancyGrid for a costmap layer) and a feedback recorder (the robot's approaches as a
    torchprox feedback log).</description>
  <maintainer email="maintainers@torchprox.invalid">torchprox</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- and onnxruntime, which has no rosdep key on most distributions: pip install onnxruntime -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
"""


def _setup_py(name: str, data: list[str]) -> str:
    files = ", ".join(repr(f"data/{f}") for f in data)
    return f'''"""ament_python set-up of {name} (written by torchprox export --format ros)."""

from setuptools import setup

PACKAGE = {name!r}

setup(
    name=PACKAGE,
    version={PACKAGE_VERSION!r},
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", ["launch/social_map.launch.py"]),
        ("share/" + PACKAGE + "/config", ["config/nav2.yaml"]),
        ("share/" + PACKAGE + "/data", [{files}]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="torchprox",
    maintainer_email="maintainers@torchprox.invalid",
    description="torchprox social costs for Nav2, and a feedback recorder",
    license="BSD-3-Clause",
    entry_points={{"console_scripts": [
        "social_map_node = " + PACKAGE + ".social_map_node:main",
        "feedback_recorder_node = " + PACKAGE + ".feedback_recorder_node:main",
    ]}},
)
'''


def _setup_cfg(name: str) -> str:
    return f"""[develop]
script_dir=$base/lib/{name}
[install]
install_scripts=$base/lib/{name}
"""


def _launch(name: str, stem: str) -> str:
    return f'''"""Both torchprox nodes of {name}: ros2 launch {name} social_map.launch.py"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory({name!r})
    data = os.path.join(share, "data")
    params = os.path.join(share, "config", "nav2.yaml")
    return LaunchDescription([
        Node(package={name!r}, executable="social_map_node", name="torchprox_social_map", output="screen",
             parameters=[params, {{"model_path": os.path.join(data, {stem + ".onnx"!r}),
                                  "map_yaml": os.path.join(data, {stem + "_map.yaml"!r})}}]),
        Node(package={name!r}, executable="feedback_recorder_node", name="torchprox_feedback_recorder",
             output="screen", parameters=[{{"log_path": os.path.expanduser("~/.ros/torchprox_feedback_log.csv")}}]),
    ])
'''


def write_ros_package(out: str | os.PathLike, stem: str, *, nav2_params: Path, data: list[Path],
                      nodes: dict[str, Path]) -> Path:
    """Write the package (module docstring) as ``out/torchprox_<stem>/``, replacing an earlier one.

    Args:
        out: the export's folder.
        stem: the export's file stem.
        nav2_params: the export's Nav2 parameter file (copied to ``config/nav2.yaml``).
        data: the model and map files (copied to ``data/``).
        nodes: ``{"social_map_node": path, "feedback_recorder_node": path}``, the node files.

    Returns:
        The package's folder. It is written beside its name and renamed into place.
    """
    name = ros_package_name(stem)
    final = Path(out) / name
    tmp = Path(out) / f".{name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        (tmp / name).mkdir(parents=True)
        for sub in ("resource", "launch", "config", "data"):
            (tmp / sub).mkdir()
        atomic_write_text(tmp / "package.xml", _package_xml(name, stem))
        atomic_write_text(tmp / "setup.py", _setup_py(name, [p.name for p in data]))
        atomic_write_text(tmp / "setup.cfg", _setup_cfg(name))
        atomic_write_text(tmp / "resource" / name, "")
        atomic_write_text(tmp / name / "__init__.py", f'"""{name}: torchprox nodes (docs/deploy.md)."""\n')
        for module, source in nodes.items():
            shutil.copyfile(source, tmp / name / f"{module}.py")
            os.chmod(tmp / name / f"{module}.py", 0o755)
        atomic_write_text(tmp / "launch" / "social_map.launch.py", _launch(name, stem))
        shutil.copyfile(nav2_params, tmp / "config" / "nav2.yaml")
        for p in data:
            shutil.copyfile(p, tmp / "data" / p.name)
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final
