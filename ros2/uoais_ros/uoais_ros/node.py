"""The ROS 2 node: the official UOAIS node's interface on the `uoais` Python package.

Topics: subscribes to colour + registered depth (ApproximateTimeSynchronizer); publishes
``/uoais/results`` (uoais_interfaces/UOAISResults) and ``/uoais/vis_img`` (rgb8). Service
``/get_uoais_results`` (uoais_interfaces/UOAISRequest) segments the latest pair in
``mode:=service``. Everything but the ROS plumbing is in ``conversions`` (tested without ROS).
"""

from __future__ import annotations

import array
import threading
import time

import message_filters
import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image, RegionOfInterest

import uoais
from uoais_interfaces.msg import UOAISResults
from uoais_interfaces.srv import UOAISRequest

from . import conversions as conv


class UoaisNode(Node):
    def __init__(self):
        super().__init__("uoais")
        defaults = conv.NodeParams()
        values = {}
        for name, default in vars(defaults).items():
            self.declare_parameter(name, default)
            values[name] = self.get_parameter(name).value
        self.params = conv.NodeParams.from_dict(values)
        p = self.params
        self.get_logger().info(f"loading UOAIS-Net: config {p.config}, weights {p.weights}, device {p.device}")
        self.predictor = uoais.Predictor(**p.predictor_kwargs())
        self.limiter = conv.RateLimiter(p.max_rate_hz)
        self.busy = threading.Lock()
        self.latest = None  # (rgb_msg, depth_msg) for the service

        self.vis_pub = self.create_publisher(Image, "/uoais/vis_img", 10)
        self.result_pub = self.create_publisher(UOAISResults, "/uoais/results", 10)
        rgb_sub = message_filters.Subscriber(self, Image, p.rgb_topic, qos_profile=qos_profile_sensor_data)
        depth_sub = message_filters.Subscriber(self, Image, p.depth_topic, qos_profile=qos_profile_sensor_data)
        self.sync = message_filters.ApproximateTimeSynchronizer([rgb_sub, depth_sub], queue_size=p.queue_size, slop=p.sync_slop)
        self.sync.registerCallback(self.on_pair)
        if p.mode == "service":
            self.srv = self.create_service(UOAISRequest, "/get_uoais_results", self.on_request)
            self.get_logger().info("uoais results at service /get_uoais_results")
        else:
            self.get_logger().info("uoais results at topic /uoais/results")
        self.get_logger().info(f"colour {p.rgb_topic}, depth {p.depth_topic}; visualisation at /uoais/vis_img")

    def on_pair(self, rgb_msg, depth_msg):
        if self.params.mode == "service":
            self.latest = (rgb_msg, depth_msg)
            return
        if not self.limiter.allow(time.monotonic()) or not self.busy.acquire(blocking=False):
            return  # rate-limited, or still busy with the previous frame: drop this one
        try:
            results = self.run(rgb_msg, depth_msg)
            if results is not None:
                self.result_pub.publish(results)
        finally:
            self.busy.release()

    def on_request(self, request, response):
        if self.latest is None:
            self.get_logger().warn("no synchronised colour/depth pair received yet")
            response.results = UOAISResults()
            return response
        with self.busy:
            results = self.run(*self.latest)
        response.results = results if results is not None else UOAISResults()
        return response

    def run(self, rgb_msg, depth_msg):
        try:
            result, colour, depth = conv.segment(self.predictor, rgb_msg, depth_msg)
        except ValueError as e:
            self.get_logger().error(f"frame refused: {e}")
            return None
        fields = conv.results_to_fields(result, self.params.mask_value)
        msg = UOAISResults()
        msg.header = rgb_msg.header
        msg.bboxes = [conv.fill(RegionOfInterest(), f) for f in fields["bboxes"]]
        msg.visible_masks = [self.image(f, rgb_msg.header) for f in fields["visible_masks"]]
        msg.amodal_masks = [self.image(f, rgb_msg.header) for f in fields["amodal_masks"]]
        msg.occlusions = fields["occlusions"]
        msg.class_names = fields["class_names"]
        msg.class_ids = fields["class_ids"]
        if self.params.publish_vis and self.vis_pub.get_subscription_count() > 0:
            self.vis_pub.publish(self.image(conv.vis_fields(uoais, result, colour, depth), rgb_msg.header))
        return msg

    @staticmethod
    def image(fields, header):
        # array('B') is the uint8[] fast path (bytes would be checked element by element).
        img = conv.fill(Image(), dict(fields, data=array.array("B", fields["data"])))
        img.header = header
        return img


def main(args=None):
    rclpy.init(args=args)
    node = UoaisNode()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
