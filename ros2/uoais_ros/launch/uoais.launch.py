"""ros2 launch uoais_ros uoais.launch.py [weights:=/path/model_final.pth config:=rgbd] [camera:=realsense|azure_kinect] [mode:=topic|service] ..."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGS = {
    "camera": "realsense",
    "mode": "topic",
    "config": "",
    "weights": "",  # "": the model shipped with uoais-rs
    "device": "cpu",
    "threads": "0",
    "score_thresh": "0.5",
    "nms_thresh": "0.5",
    "use_cgnet": "false",
    "cgnet_weights": "rgbd_fg.pth",
    "max_rate_hz": "0.0",
}


def nodes(context):
    get = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    params_file = os.path.join(get_package_share_directory("uoais_ros"), "config", f"{get('camera')}.yaml")
    overrides = {
        "mode": get("mode"),
        "config": get("config"),
        "weights": get("weights"),
        "device": get("device"),
        "threads": int(get("threads")),
        "score_thresh": float(get("score_thresh")),
        "nms_thresh": float(get("nms_thresh")),
        "use_cgnet": get("use_cgnet").lower() == "true",
        "cgnet_weights": get("cgnet_weights"),
        "max_rate_hz": float(get("max_rate_hz")),
    }
    return [Node(package="uoais_ros", executable="uoais_node", name="uoais", output="screen", parameters=[params_file, overrides])]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(k, default_value=v) for k, v in ARGS.items()] + [OpaqueFunction(function=nodes)])
