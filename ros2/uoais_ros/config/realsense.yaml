# uoais_node parameters for an Intel RealSense (realsense-ros 4.x on ROS 2), launched with
#   ros2 launch realsense2_camera rs_launch.py align_depth.enable:=true
uoais:
  ros__parameters:
    mode: topic
    rgb_topic: /camera/camera/color/image_raw
    depth_topic: /camera/camera/aligned_depth_to_color/image_raw   # 16UC1, millimetres
    config: ""  # with weights: rgbd, depth or a YAML file
    weights: ""  # "": the shipped model (ours, depth-only); or the official model_final.pth (non-commercial research only)
    device: cpu
    threads: 0
    score_thresh: 0.5
    nms_thresh: 0.5
    use_cgnet: false
    cgnet_weights: rgbd_fg.pth
    max_rate_hz: 0.0
    sync_slop: 0.05
    queue_size: 2
    publish_vis: true
    mask_value: 1
