"""The node's pure functions, without ROS: Image <-> numpy for every encoding, REP 118 depth,
results -> UOAISResults fields, parameters, rate limiting; and the whole per-frame path on the
tiny model with messages built by hand."""

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(REPO / "python" / "tests"))

from uoais_ros import conversions as conv  # noqa: E402

TINY = REPO / "tests" / "fixtures" / "tiny_rgbd"


def msg(a, encoding, bigendian=False, pad=0):
    """A sensor_msgs/Image stand-in holding `a`, rows padded by `pad` bytes."""
    a = np.asarray(a)
    h, w = a.shape[:2]
    order = ">" if bigendian else "<"
    raw = np.ascontiguousarray(a.astype(a.dtype.newbyteorder(order))).view(np.uint8).reshape(h, -1)
    rows = np.concatenate([raw, np.full((h, pad), 0xEE, dtype=np.uint8)], axis=1)
    return SimpleNamespace(height=h, width=w, encoding=encoding, is_bigendian=int(bigendian), step=rows.shape[1], data=rows.tobytes(), header=None)


def test_image_to_numpy_every_encoding_with_padding_and_byte_order():
    rng = np.random.default_rng(0)
    cases = [
        ("rgb8", rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)),
        ("bgra8", rng.integers(0, 256, (5, 7, 4), dtype=np.uint8)),
        ("mono8", rng.integers(0, 256, (5, 7), dtype=np.uint8)),
        ("16UC1", rng.integers(0, 65536, (5, 7), dtype=np.uint16)),
        ("mono16", rng.integers(0, 65536, (5, 7), dtype=np.uint16)),
        ("32FC1", rng.normal(1.0, 0.5, (5, 7)).astype(np.float32)),
    ]
    for enc, a in cases:
        for bigendian in (False, True):
            for pad in (0, 3):
                got = conv.image_to_numpy(msg(a, enc, bigendian, pad))
                assert got.dtype == a.dtype.newbyteorder("=") and got.shape == a.shape, enc
                assert np.array_equal(got, a), (enc, bigendian, pad)
        # numpy -> Image fields -> numpy is the identity.
        f = conv.numpy_to_image_fields(a, enc)
        assert f["step"] == a.shape[1] * a.itemsize * (a.shape[2] if a.ndim == 3 else 1)
        assert np.array_equal(conv.image_to_numpy(SimpleNamespace(**f)), a)


def test_bad_images_are_value_errors():
    a = np.zeros((4, 4), dtype=np.uint16)
    with pytest.raises(ValueError, match="unsupported image encoding 'yuv422'"):
        conv.image_to_numpy(msg(a, "yuv422"))
    short = msg(a, "16UC1")
    short.data = short.data[:-5]
    with pytest.raises(ValueError, match="bytes of data"):
        conv.image_to_numpy(short)
    bad_step = msg(a, "16UC1")
    bad_step.step = 4
    with pytest.raises(ValueError, match="smaller than a row"):
        conv.image_to_numpy(bad_step)
    with pytest.raises(ValueError, match="needs uint8 pixels"):
        conv.numpy_to_image_fields(a, "mono8")


def test_colour_encodings():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    c = conv.colour_from_image(msg(rgb, "rgb8"))
    assert not c.bgr and np.array_equal(c.pixels, rgb)
    c = conv.colour_from_image(msg(rgb, "bgr8"))
    assert c.bgr and np.array_equal(c.pixels, rgb)
    rgba = np.concatenate([rgb, np.full((2, 3, 1), 9, np.uint8)], axis=2)
    c = conv.colour_from_image(msg(rgba, "bgra8"))
    assert c.bgr and np.array_equal(c.pixels, rgb)
    c = conv.colour_from_image(msg(rgb[:, :, 0], "mono8"))
    assert c.pixels.shape == (2, 3, 3) and np.array_equal(c.pixels[:, :, 2], rgb[:, :, 0])
    with pytest.raises(ValueError, match="colour image encoding '16UC1'"):
        conv.colour_from_image(msg(np.zeros((2, 2), np.uint16), "16UC1"))


def test_rep118_depth_is_passed_on_unclamped():
    mm = np.array([[0, 500], [65535, 1200]], dtype=np.uint16)
    d = conv.depth_from_image(msg(mm, "16UC1"))
    assert (d.depth_unit, d.nan_as_invalid) == ("mm", False) and np.array_equal(d.pixels, mm)
    m = np.array([[np.nan, 0.5], [70.0, np.inf]], dtype=np.float32)
    d = conv.depth_from_image(msg(m, "32FC1", bigendian=True))
    assert (d.depth_unit, d.nan_as_invalid) == ("m", True)
    assert d.pixels.dtype == np.float32 and d.pixels[1, 0] == 70.0 and math.isnan(d.pixels[0, 0]) and math.isinf(d.pixels[1, 1])
    with pytest.raises(ValueError, match="not REP 118 depth"):
        conv.depth_from_image(msg(np.zeros((2, 2, 3), np.uint8), "rgb8"))


def test_boxes_become_non_negative_rois_inside_the_image():
    assert conv.box_to_roi([10.2, 20.7, 30.1, 40.0], (480, 640)) == {"x_offset": 10, "y_offset": 20, "width": 21, "height": 20, "do_rectify": False}
    # Outside and reversed boxes: clipped, never negative (the official node wrote x2 as width).
    r = conv.box_to_roi([-5.0, -3.0, 700.0, 500.0], (480, 640))
    assert (r["x_offset"], r["y_offset"], r["width"], r["height"]) == (0, 0, 640, 480)
    r = conv.box_to_roi([50.0, 60.0, 40.0, 55.0], (480, 640))
    assert (r["x_offset"], r["y_offset"], r["width"], r["height"]) == (40, 55, 10, 5)
    r = conv.box_to_roi([900.0, 10.0, 950.0, 20.0], (480, 640))
    assert r["width"] == 0 and r["x_offset"] == 640
    with pytest.raises(ValueError):
        conv.box_to_roi([0, 0, float("nan"), 1], (4, 4))


def test_masks_are_mono8():
    m = np.array([[True, False], [False, True]])
    f = conv.mask_to_image_fields(m)
    assert f["encoding"] == "mono8" and f["data"] == bytes([1, 0, 0, 1])
    assert conv.mask_to_image_fields(m, 255)["data"] == bytes([255, 0, 0, 255])
    with pytest.raises(ValueError):
        conv.mask_to_image_fields(m, 0)


def test_results_to_fields():
    masks = np.zeros((2, 4, 5), dtype=bool)
    masks[0, 1:3, 1:4] = True
    r = SimpleNamespace(
        boxes=np.array([[1, 1, 4, 3], [0, 0, 5, 4]], dtype=np.float32),
        occluded=np.array([True, False]),
        visible_masks=masks,
        amodal_masks=masks | True,
        image_size=(4, 5),
    )
    f = conv.results_to_fields(r)
    assert f["occlusions"] == [1, 0] and f["class_names"] == ["object", "object"] and f["class_ids"] == [0, 0]
    assert f["bboxes"][0] == {"x_offset": 1, "y_offset": 1, "width": 3, "height": 2, "do_rectify": False}
    assert [(m["height"], m["width"]) for m in f["visible_masks"]] == [(4, 5), (4, 5)]
    assert f["amodal_masks"][1]["data"] == bytes([1] * 20)


def test_rate_limiter_and_params():
    lim = conv.RateLimiter(2.0)
    assert [lim.allow(t) for t in (0.0, 0.1, 0.49, 0.5, 0.7, 1.01)] == [True, False, False, True, False, True]
    assert all(conv.RateLimiter(0).allow(t) for t in (0.0, 0.0, 0.001))
    p = conv.NodeParams.from_dict({"score_thresh": 0.7, "nms_thresh": 0.3, "mode": "service", "threads": 2})
    assert (p.score_thresh, p.nms_thresh, p.mode) == (0.7, 0.3, "service")
    k = p.predictor_kwargs()
    assert (k["score_thresh"], k["nms_thresh"], k["threads"], k["cgnet"]) == (0.7, 0.3, 2, None)
    assert (k["config"], k["weights"]) == (None, None), "no weights given: the shipped model"
    k = conv.NodeParams.from_dict({"config": "rgbd", "weights": "w.pth"}).predictor_kwargs()
    assert (k["config"], k["weights"]) == ("rgbd", "w.pth")
    assert conv.NodeParams().rgb_topic == "/camera/camera/color/image_raw"
    for bad in ({"mode": "stream"}, {"score_thresh": 1.5}, {"nms_thresh": -0.1}, {"colour": 1}, {"max_rate_hz": -1}, {"mask_value": 256}):
        with pytest.raises(ValueError):
            conv.NodeParams.from_dict(bad)


@pytest.fixture(scope="module")
def model():
    import uoais

    return uoais, uoais.Predictor(config=str(TINY / "config.yaml"), weights=str(TINY / "model_final.pth"), threads=2)


@pytest.fixture(scope="module")
def frame():
    from conftest import read_png

    return read_png(TINY / "rgb.png"), read_png(TINY / "depth.png")


def test_a_frame_through_the_node_path_at_camera_resolution(model, frame):
    uoais, _ = model
    # A low threshold: the random-weight tiny model is unsure at this resolution.
    predictor = uoais.Predictor(config=str(TINY / "config.yaml"), weights=str(TINY / "model_final.pth"), threads=2, score_thresh=0.05)
    rgb, depth = frame
    # A 320x240 camera: the results come at its resolution (the official node gave 640x480).
    rgb_s, depth_s = np.ascontiguousarray(rgb[::2, ::2]), np.ascontiguousarray(depth[::2, ::2])
    result, colour, d = conv.segment(predictor, msg(rgb_s[:, :, ::-1], "bgr8", pad=2), msg(depth_s, "16UC1", bigendian=True))
    assert result.image_size == (240, 320)
    direct = predictor(rgb_s, depth_s)
    assert result.to_json() == direct.to_json()
    f = conv.results_to_fields(result)
    assert len(f["bboxes"]) == len(result) > 0
    for k, roi in enumerate(f["bboxes"]):
        assert roi["width"] >= 0 and roi["height"] >= 0
        ys, xs = np.nonzero(result.amodal_masks[k])
        assert xs.min() >= roi["x_offset"] and xs.max() < roi["x_offset"] + roi["width"]
        assert ys.min() >= roi["y_offset"] and ys.max() < roi["y_offset"] + roi["height"]
        img = conv.image_to_numpy(SimpleNamespace(**f["visible_masks"][k]))
        assert img.shape == (240, 320) and np.array_equal(img == 1, result.visible_masks[k])
    vis = conv.vis_fields(uoais, result, colour, d)
    assert (vis["encoding"], vis["height"], vis["width"]) == ("rgb8", 240, 320)


def test_32fc1_metres_with_nan_holes_match_16uc1_millimetres(model, frame):
    _, predictor = model
    rgb, depth = frame
    mm, _, _ = conv.segment(predictor, msg(rgb, "rgb8"), msg(depth, "16UC1"))
    metres = depth.astype(np.float32) / 1000.0
    metres[depth == 0] = np.nan  # REP 118: no measurement (16UC1's 0)
    m, _, d = conv.segment(predictor, msg(rgb, "rgb8"), msg(metres, "32FC1"))
    assert d.nan_as_invalid and d.depth_unit == "m"
    assert len(m) == len(mm)
    assert np.allclose(m.boxes, mm.boxes, atol=0.5) and np.allclose(m.scores, mm.scores, atol=1e-3)
    # Holes anywhere are "no measurement", not an error.
    metres[:40, :40] = np.nan
    metres[40:60, :40] = np.inf
    conv.segment(predictor, msg(rgb, "rgb8"), msg(metres, "32FC1"))


def test_mismatched_or_wrong_depth_is_refused(model, frame):
    _, predictor = model
    rgb, depth = frame
    with pytest.raises(ValueError, match="registered to the colour"):
        conv.segment(predictor, msg(rgb, "rgb8"), msg(depth[:240, :320], "16UC1"))
    # Metres sent as 16UC1 (values below 20): the library's unit check, not a silent result.
    with pytest.raises(ValueError, match="looks like metres"):
        conv.segment(predictor, msg(rgb, "rgb8"), msg((depth // 1000).astype(np.uint16) + 1, "16UC1"))


def test_node_launch_and_setup_files_compile():
    """rclpy is not installed here: the ROS-facing files are at least checked to be valid
    Python (and the node to use only the conversions tested above)."""
    pkg = HERE.parent
    for f in (pkg / "uoais_ros" / "node.py", pkg / "launch" / "uoais.launch.py", pkg / "setup.py"):
        compile(f.read_text(), str(f), "exec")
    node = (pkg / "uoais_ros" / "node.py").read_text()
    for name in ("segment", "results_to_fields", "vis_fields", "RateLimiter", "NodeParams"):
        assert f"conv.{name}" in node, name
    for topic in ('"/uoais/results"', '"/uoais/vis_img"', '"/get_uoais_results"'):
        assert topic in node, topic
