# The results of UOAIS-Net on one RGB-D frame (the official node's message, same fields).
# Everything is in the pixel frame of the colour image named by `header`.
std_msgs/Header header

# amodal bounding boxes in pixels: x_offset, y_offset = top-left corner; width, height >= 0
sensor_msgs/RegionOfInterest[] bboxes

# visible masks, mono8, camera resolution; pixel value mask_value (default 1) inside, 0 outside
sensor_msgs/Image[] visible_masks

# amodal masks (visible + hidden parts), mono8, camera resolution
sensor_msgs/Image[] amodal_masks

# occlusions of each instance (0: not-occluded, 1: occluded)
int32[] occlusions

# String class names for each instance (default: object)
string[] class_names

# class IDs for each instance (default: 0)
int32[] class_ids
