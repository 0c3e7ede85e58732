# uoais_node parameters for an Azure Kinect (Azure_Kinect_ROS_Driver, ROS 2 branch), launched
# with depth registered to colour (depth_to_rgb; 16UC1 mm, or 32FC1 m with depth_unit:=32FC1).
uoais:
  ros__parameters:
    mode: topic
    rgb_topic: /rgb/image_raw          # bgra8
    depth_topic: /depth_to_rgb/image_raw
    config: ""  # with weights: rgbd, depth or a YAML file
    weights: ""  # "": the shipped model (ours, depth-only); or the official model_final.pth (non-commercial research only)
    score_thresh: 0.5
    nms_thresh: 0.5
    sync_slop: 0.05
