"""Every conversion of the node, as pure functions of plain values (no ROS import), so that
they run and are tested without ROS: sensor_msgs/Image <-> numpy for each encoding, REP 118
depth, results -> UOAISResults fields, the rate limiter and the parameters.

Image-like inputs need only the attributes of sensor_msgs/Image: ``height``, ``width``,
``encoding``, ``is_bigendian``, ``step``, ``data``. Outputs are dicts of the message fields,
which the node copies into the real messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

# encoding -> (numpy dtype, channels)
ENCODINGS: Dict[str, Tuple[str, int]] = {
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "8UC3": ("u1", 3),
    "mono16": ("u2", 1),
    "16UC1": ("u2", 1),
    "32FC1": ("f4", 1),
}

COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8UC3")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")


def image_to_numpy(msg: Any) -> np.ndarray:
    """An Image message's pixels as an (H, W) or (H, W, C) array in native byte order,
    honouring ``step`` (row padding) and ``is_bigendian``. Raises ValueError on an unknown
    encoding or a data size that does not match."""
    enc = msg.encoding
    if enc not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {enc!r} (supported: {', '.join(ENCODINGS)})")
    kind, channels = ENCODINGS[enc]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    h, w = int(msg.height), int(msg.width)
    row = w * channels * dtype.itemsize
    step = int(msg.step)
    if h == 0 or w == 0:
        raise ValueError(f"empty {enc} image ({w}x{h})")
    if step < row:
        raise ValueError(f"{enc} image: step {step} is smaller than a row ({row} bytes for width {w})")
    data = msg.data if isinstance(msg.data, (bytes, bytearray, memoryview)) else bytes(msg.data)
    if len(data) < step * (h - 1) + row:
        raise ValueError(f"{enc} image: {len(data)} bytes of data for {h} rows of step {step}")
    rows = np.frombuffer(data, dtype=np.uint8)[: step * h]
    if len(rows) < step * h:  # the last row may come without its padding
        rows = np.concatenate([rows, np.zeros(step * h - len(rows), dtype=np.uint8)])
    px = rows.reshape(h, step)[:, :row].copy().view(dtype).reshape(h, w, channels)
    px = px.astype(dtype.newbyteorder("="), copy=False)
    return px[:, :, 0] if channels == 1 else px


@dataclass
class Colour:
    """A colour frame ready for ``uoais.Predictor``: HxWx3 uint8 and its channel order."""

    pixels: np.ndarray
    bgr: bool


def colour_from_image(msg: Any) -> Colour:
    """rgb8/bgr8 as they are, rgba8/bgra8 without alpha, mono8 replicated to 3 channels;
    8UC3 is taken for bgr8 (OpenCV's order, what cv_bridge writes for it)."""
    if msg.encoding not in COLOUR_ENCODINGS:
        raise ValueError(f"colour image encoding {msg.encoding!r} is not one of {', '.join(COLOUR_ENCODINGS)}")
    a = image_to_numpy(msg)
    enc = msg.encoding
    if enc == "mono8":
        return Colour(np.repeat(a[:, :, None], 3, axis=2), False)
    if enc in ("rgba8", "bgra8"):
        a = a[:, :, :3]
    return Colour(np.ascontiguousarray(a), enc in ("bgr8", "bgra8", "8UC3"))


@dataclass
class Depth:
    """A depth frame ready for ``uoais.Predictor``: the array, its unit, and whether
    non-finite values mean "no measurement"."""

    pixels: np.ndarray
    depth_unit: str
    nan_as_invalid: bool


def depth_from_image(msg: Any) -> Depth:
    """REP 118 depth: 16UC1 (or mono16) in millimetres, 0 = no measurement; 32FC1 in metres,
    NaN (and +-inf, REP 117) = no measurement. Values are passed on unchanged: nothing is
    clamped or rescaled here; the library converts metres to millimetres and refuses depth
    that looks like the wrong unit."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise ValueError(
            f"depth image encoding {msg.encoding!r} is not REP 118 depth: give 16UC1 (millimetres) or 32FC1 (metres)"
        )
    a = image_to_numpy(msg)
    if msg.encoding == "32FC1":
        return Depth(a.astype(np.float32, copy=False), "m", True)
    return Depth(a.astype(np.uint16, copy=False), "mm", False)


def numpy_to_image_fields(a: np.ndarray, encoding: str) -> Dict[str, Any]:
    """The fields of a sensor_msgs/Image holding ``a`` (mono8: HxW uint8; rgb8/bgr8: HxWx3
    uint8; 16UC1: HxW uint16; 32FC1: HxW float32), little-endian, unpadded."""
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r}")
    kind, channels = ENCODINGS[encoding]
    a = np.asarray(a)
    want = np.dtype(kind)
    if a.dtype != want:
        raise ValueError(f"{encoding} needs {want} pixels, got {a.dtype}")
    if (channels == 1 and a.ndim != 2) or (channels > 1 and (a.ndim != 3 or a.shape[2] != channels)):
        raise ValueError(f"{encoding} needs shape (H, W{'' if channels == 1 else f', {channels}'}), got {a.shape}")
    h, w = a.shape[:2]
    le = np.ascontiguousarray(a.astype(want.newbyteorder("<"), copy=False))
    return {
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": w * channels * want.itemsize,
        "data": le.tobytes(),
    }


def box_to_roi(box: Sequence[float], image_size: Tuple[int, int]) -> Dict[str, Any]:
    """An (x1, y1, x2, y2) box as RegionOfInterest fields inside an (H, W) image: the pixels
    the box touches, x_offset/y_offset the top-left one, width/height >= 0 (the official node
    put x2/y2 into width/height)."""
    h, w = image_size
    x1, y1, x2, y2 = (float(v) for v in box)
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)):
        raise ValueError(f"non-finite box {box}")
    left = min(max(int(math.floor(min(x1, x2))), 0), w)
    top = min(max(int(math.floor(min(y1, y2))), 0), h)
    right = min(max(int(math.ceil(max(x1, x2))), 0), w)
    bottom = min(max(int(math.ceil(max(y1, y2))), 0), h)
    return {"x_offset": left, "y_offset": top, "width": right - left, "height": bottom - top, "do_rectify": False}


def mask_to_image_fields(mask: np.ndarray, mask_value: int = 1) -> Dict[str, Any]:
    """A boolean (H, W) mask as mono8 Image fields: ``mask_value`` inside, 0 outside."""
    if not 1 <= int(mask_value) <= 255:
        raise ValueError(f"mask_value must be within 1..255, got {mask_value}")
    return numpy_to_image_fields(np.where(np.asarray(mask, dtype=bool), np.uint8(mask_value), np.uint8(0)), "mono8")


def results_to_fields(result: Any, mask_value: int = 1) -> Dict[str, Any]:
    """A ``uoais.Result`` (or anything with ``boxes``, ``occluded``, ``visible_masks``,
    ``amodal_masks``, ``image_size``) as the fields of UOAISResults but the header.
    Instances are in the result's order (descending score)."""
    n = len(result.occluded)
    return {
        "bboxes": [box_to_roi(result.boxes[i], result.image_size) for i in range(n)],
        "visible_masks": [mask_to_image_fields(result.visible_masks[i], mask_value) for i in range(n)],
        "amodal_masks": [mask_to_image_fields(result.amodal_masks[i], mask_value) for i in range(n)],
        "occlusions": [int(bool(o)) for o in result.occluded],
        "class_names": ["object"] * n,
        "class_ids": [0] * n,
    }


def check_same_size(colour: Optional[np.ndarray], depth: np.ndarray) -> None:
    """The node needs depth registered to the colour image (aligned_depth_to_color /
    depth_to_rgb topics): same size."""
    if colour is not None and colour.shape[:2] != depth.shape[:2]:
        (ch, cw), (dh, dw) = colour.shape[:2], depth.shape[:2]
        raise ValueError(
            f"colour image is {cw}x{ch} but depth image is {dw}x{dh}; subscribe to depth registered to the colour "
            "camera (RealSense: aligned_depth_to_color, Azure Kinect: depth_to_rgb)"
        )


def stamp_seconds(stamp: Any) -> float:
    """A builtin_interfaces/Time as seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


class RateLimiter:
    """Lets through at most ``max_rate_hz`` frames per second (0: all of them); ``allow(t)``
    with a monotonic time in seconds."""

    def __init__(self, max_rate_hz: float):
        if not (max_rate_hz >= 0 and math.isfinite(max_rate_hz)):
            raise ValueError(f"max_rate_hz must be >= 0, got {max_rate_hz}")
        self.period = 0.0 if max_rate_hz == 0 else 1.0 / max_rate_hz
        self.last: Optional[float] = None

    def allow(self, now: float) -> bool:
        if self.last is not None and now - self.last < self.period:
            return False
        self.last = now
        return True


# Topic defaults of the common cameras' ROS 2 drivers (depth registered to colour).
CAMERA_TOPICS: Dict[str, Tuple[str, str]] = {
    # realsense-ros 4.x (ROS 2): namespace `camera`, node `camera`, align_depth.enable:=true
    "realsense": ("/camera/camera/color/image_raw", "/camera/camera/aligned_depth_to_color/image_raw"),
    # Azure Kinect ROS driver (ROS 2 branch): depth registered to the colour camera
    "azure_kinect": ("/rgb/image_raw", "/depth_to_rgb/image_raw"),
}


@dataclass
class NodeParams:
    """The node's parameters with their defaults (ROS parameter names = field names)."""

    mode: str = "topic"  # topic | service
    rgb_topic: str = CAMERA_TOPICS["realsense"][0]
    depth_topic: str = CAMERA_TOPICS["realsense"][1]
    config: str = ""  # preset or detectron2 YAML; "" with weights: rgbd
    weights: str = ""  # "": the model shipped with uoais-rs (depth-only, ours, docs/models/README.md)
    device: str = "cpu"
    threads: int = 0  # 0: all cores
    score_thresh: float = 0.5
    nms_thresh: float = 0.5  # independent of score_thresh (the official node tied them)
    use_cgnet: bool = False
    cgnet_weights: str = "rgbd_fg.pth"
    max_rate_hz: float = 0.0  # 0: every synchronised pair (frames arriving while busy are dropped)
    sync_slop: float = 0.05  # seconds between colour and depth stamps
    queue_size: int = 2
    publish_vis: bool = True
    mask_value: int = 1  # mono8 value inside masks (the official node: 1)

    def validate(self) -> "NodeParams":
        if self.mode not in ("topic", "service"):
            raise ValueError(f"mode must be 'topic' or 'service', got {self.mode!r}")
        for name in ("score_thresh", "nms_thresh"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be within [0, 1], got {v}")
        if self.threads < 0:
            raise ValueError(f"threads must be >= 0, got {self.threads}")
        if self.sync_slop <= 0 or self.queue_size < 1:
            raise ValueError("sync_slop must be > 0 and queue_size >= 1")
        if not 1 <= self.mask_value <= 255:
            raise ValueError(f"mask_value must be within 1..255, got {self.mask_value}")
        RateLimiter(self.max_rate_hz)
        return self

    @staticmethod
    def from_dict(values: Dict[str, Any]) -> "NodeParams":
        p = NodeParams()
        for k, v in values.items():
            if not hasattr(p, k):
                raise ValueError(f"unknown parameter {k!r}")
            default = getattr(p, k)
            setattr(p, k, type(default)(v))
        return p.validate()

    def predictor_kwargs(self) -> Dict[str, Any]:
        """Arguments of ``uoais.Predictor``."""
        return {
            "config": self.config or None,
            "weights": self.weights or None,
            "device": self.device,
            "threads": None if self.threads == 0 else self.threads,
            "score_thresh": self.score_thresh,
            "nms_thresh": self.nms_thresh,
            "cgnet": self.cgnet_weights if self.use_cgnet else None,
        }


def segment(predictor: Any, rgb_msg: Any, depth_msg: Any):
    """The node's whole per-frame work but publishing: Image messages -> ``uoais.Result`` at
    the camera resolution. Raises ValueError (bad encodings, sizes, units)."""
    colour = colour_from_image(rgb_msg) if rgb_msg is not None else None
    depth = depth_from_image(depth_msg)
    check_same_size(None if colour is None else colour.pixels, depth.pixels)
    return predictor(
        None if colour is None else colour.pixels,
        depth.pixels,
        bgr=False if colour is None else colour.bgr,
        depth_unit=depth.depth_unit,
        nan_as_invalid=depth.nan_as_invalid,
        original_size=True,
    ), colour, depth


def vis_fields(uoais_module: Any, result: Any, colour: Optional[Colour], depth: Depth) -> Dict[str, Any]:
    """/uoais/vis_img: the prediction panel (colour with the instances drawn) as rgb8 fields.
    ``uoais.visualize`` draws colour | depth | predictions; the node publishes the last
    third at the camera resolution, as the official node does (without the legend strip that
    ``uoais.visualize`` adds below the panels)."""
    img = uoais_module.visualize(
        None if colour is None else colour.pixels,
        depth.pixels,
        result,
        bgr=False if colour is None else colour.bgr,
        depth_unit=depth.depth_unit,
        nan_as_invalid=depth.nan_as_invalid,
    )
    h, w = depth.pixels.shape[0], img.shape[1] // 3
    return numpy_to_image_fields(np.ascontiguousarray(img[:h, 2 * w:]), "rgb8")


def fill(msg: Any, fields: Dict[str, Any]) -> Any:
    """Copies ``fields`` onto a message object (for plain-valued fields)."""
    for k, v in fields.items():
        setattr(msg, k, v)
    return msg

