"""The Python package against the CLI on the tiny fixture: same JSON, same visualisation, the
units and error types, and the GIL released during inference."""

import json
import subprocess
import threading
import time

import numpy as np
import pytest

import uoais
from conftest import OSD, TINY, infer, read_png, uoais_bin, write_png


def test_result_equals_the_cli_json(predictor, tiny_frame, tmp_path):
    rgb, depth = tiny_frame
    cli_json, cli_png = infer(TINY / "rgb.png", TINY / "depth.png", tmp_path)
    r = predictor(rgb, depth, image="rgb.png")
    assert r.to_json() == cli_json
    # At the network size (infer's default) too: the tiny frame is 640x480 already.
    r_net = predictor(rgb, depth, image="rgb.png", original_size=False)
    assert r_net.to_json() == cli_json

    # The arrays say what the JSON says.
    rec = json.loads(cli_json)
    n = len(rec["instances"])
    assert len(r) == n > 0
    assert r.boxes.shape == (n, 4) and r.boxes.dtype == np.float32
    assert r.scores.shape == (n,) and r.occluded.dtype == bool and r.occlusion_scores.shape == (n,)
    for k, inst in enumerate(rec["instances"]):
        assert np.allclose(r.boxes[k], inst["box"], atol=1e-4)
        assert abs(r.scores[k] - inst["score"]) < 1e-6
        assert bool(r.occluded[k]) == inst["occluded"]
    for masks in (r.visible_masks, r.amodal_masks, r.invisible_masks):
        assert masks.shape == (n, 480, 640) and masks.dtype == bool
    expect_invisible = (r.amodal_masks ^ r.visible_masks) & r.occluded[:, None, None]
    assert (r.invisible_masks == expect_invisible).all()
    assert r.visible_masks.sum() > 0

    # The visualisation is infer's PNG, pixel for pixel.
    vis = uoais.visualize(rgb, depth, r_net)
    assert vis.shape == (480 + 22, 3 * 640, 3) and vis.dtype == np.uint8  # 22: the legend (LEGEND_HEIGHT)
    assert uoais.encode_png(vis) == cli_png


def test_bgr_and_per_call_thresholds(predictor, tiny_frame, tmp_path):
    rgb, depth = tiny_frame
    base = predictor(rgb, depth, image="rgb.png").to_json()
    assert predictor(np.ascontiguousarray(rgb[:, :, ::-1]), depth, bgr=True, image="rgb.png").to_json() == base
    cli_json, _ = infer(TINY / "rgb.png", TINY / "depth.png", tmp_path, "--score-thresh", "0.2", "--nms-thresh", "0.3", "--no-vis")
    assert predictor(rgb, depth, score_thresh=0.2, nms_thresh=0.3, image="rgb.png").to_json() == cli_json


def test_masks_in_the_input_frame(predictor, tmp_path):
    # A 320x240 frame: results at its resolution, as `infer --original-size`.
    rgb = read_png(OSD / "image_color" / "learn6.png")[::2, ::2]
    depth = read_png(OSD / "disparity" / "learn6.png")[::2, ::2]
    write_png(tmp_path / "small.png", rgb)
    (tmp_path / "d").mkdir()
    write_png(tmp_path / "d" / "small.png", depth)
    cli_json, _ = infer(tmp_path / "small.png", tmp_path / "d" / "small.png", tmp_path, "--original-size", "--no-vis")
    r = predictor(rgb, depth, image="small.png")
    assert r.image_size == (240, 320)
    assert r.visible_masks.shape == (len(r), 240, 320)
    assert r.to_json() == cli_json
    assert uoais.visualize(rgb, depth, r).shape == (240 + 22, 960, 3)  # the panels and the legend


def test_float_metres_depth(predictor, tiny_frame):
    rgb, depth = tiny_frame
    mm = predictor(rgb, depth)
    metres = depth.astype(np.float32) / 1000.0
    m = predictor(rgb, metres, depth_unit="m")
    assert len(m) == len(mm)
    assert np.allclose(m.scores, mm.scores, atol=1e-3)
    # float32 millimetres, and NaN as "no measurement" when asked.
    assert predictor(rgb, depth.astype(np.float32), depth_unit="mm").to_json() == mm.to_json()
    holes = metres.copy()
    holes[:4, :4] = np.nan
    assert len(predictor(rgb, holes, depth_unit="m", nan_as_invalid=True)) >= 0


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda rgb, d: (rgb, d.astype(np.float32)), "needs an explicit depth_unit"),
        (lambda rgb, d: (rgb, (d // 8).astype(np.uint8)), "8-bit depth image"),
        (lambda rgb, d: (rgb, np.full_like(d, 3)), "depth_unit='m' for metres"),
        (lambda rgb, d: (rgb, np.zeros_like(d)), "no valid pixel"),
        (lambda rgb, d: (rgb, d[:240, :320]), "they must be the same size"),
        (lambda rgb, d: (rgb[:, :, :2], d), "HxWx3"),
        (lambda rgb, d: (rgb.astype(np.float32), d), "must be uint8"),
        (lambda rgb, d: (None, d), "needs a colour image"),
        (lambda rgb, d: (rgb, np.where(d > 900, np.nan, d / 1000.0).astype(np.float32)), "nan_as_invalid=True"),
    ],
)
def test_bad_input_is_a_value_error_with_the_library_message(predictor, tiny_frame, make, needle):
    rgb, depth = make(*tiny_frame)
    unit = "m" if "nan_as_invalid" in needle else None
    with pytest.raises(ValueError, match=None) as e:
        predictor(rgb, depth, depth_unit=unit)
    assert needle in str(e.value), str(e.value)


def test_bad_thresholds_and_units(predictor, tiny_frame):
    rgb, depth = tiny_frame
    with pytest.raises(ValueError, match="score_thresh must be within"):
        predictor(rgb, depth, score_thresh=1.5)
    with pytest.raises(ValueError, match="depth_unit must be"):
        predictor(rgb, depth, depth_unit="furlong")


def test_missing_and_bad_files(tmp_path):
    w = TINY / "model_final.pth"
    with pytest.raises(FileNotFoundError, match="weights file .* does not exist"):
        uoais.Predictor(config=str(TINY / "config.yaml"), weights=str(tmp_path / "nope.pth"))
    with pytest.raises(FileNotFoundError, match="config file .* does not exist"):
        uoais.Predictor(config=str(tmp_path / "nope.yaml"), weights=str(w))
    with pytest.raises(ValueError, match="neither a preset"):
        uoais.Predictor(config="rgbdd", weights=str(w))
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="cannot load UOAIS-Net weights"):
        uoais.Predictor(config=str(TINY / "config.yaml"), weights=str(junk))
    with pytest.raises(ValueError, match="device must be"):
        uoais.Predictor(config=str(TINY / "config.yaml"), weights=str(w), device="tpu")


def test_inference_releases_the_gil(predictor, tiny_frame):
    """Two threads infer at once, and the main thread runs Python meanwhile: their native
    calls overlap in time, which cannot happen if a call held the GIL."""
    rgb, depth = tiny_frame
    spans = {0: [], 1: []}
    ticks = []
    barrier = threading.Barrier(3)
    done = threading.Event()

    def work(k):
        barrier.wait()
        for _ in range(2):
            t0 = time.perf_counter()
            predictor(rgb, depth)
            spans[k].append((t0, time.perf_counter()))

    threads = [threading.Thread(target=work, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    barrier.wait()
    deadline = time.perf_counter() + 120
    while any(t.is_alive() for t in threads) and time.perf_counter() < deadline:
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    for t in threads:
        t.join()
    done.set()

    def middle(span):
        a, b = span
        d = b - a
        return a + d / 4, b - d / 4

    # The main thread ran Python in the middle of native calls.
    inside = sum(1 for s in spans[0] + spans[1] for t in ticks if middle(s)[0] < t < middle(s)[1])
    assert inside > 0, f"no Python ran during inference: spans {spans}"
    # The two inference threads overlapped.
    overlap = sum(max(0.0, min(a1, b1) - max(a0, b0)) for (a0, a1) in spans[0] for (b0, b1) in spans[1])
    shortest = min(b - a for s in spans.values() for a, b in s)
    assert overlap > shortest / 2, f"calls did not overlap: {spans}"


def test_repr_and_properties(predictor, tiny_frame):
    r = predictor(*tiny_frame)
    assert repr(r).startswith(f"uoais.Result({len(r)} instances")
    assert predictor.input_size == (640, 480)
    assert predictor.threads == 2
    assert uoais.__version__


def test_the_shipped_model_by_default(tmp_path):
    """No config and no weights: the model compiled into the library, as `uoais infer`
    without --weights (same JSON); a config alone is refused."""
    p = uoais.Predictor(threads=2)
    assert p.config.startswith("models/depth-small") and p.input_size == (320, 240)
    rgb, depth = read_png(OSD / "image_color" / "test42.png"), read_png(OSD / "disparity" / "test42.png")
    r = p(rgb, depth, image="test42.png")
    out = tmp_path / "cli"
    cmd = [str(uoais_bin()), "infer", "--threads", "2", "--rgb", str(OSD / "image_color" / "test42.png"),
           "--depth", str(OSD / "disparity" / "test42.png"), "--out", str(out), "--no-vis"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert r.to_json() == (out / "test42.json").read_text()
    with pytest.raises(ValueError, match="needs weights"):
        uoais.Predictor(config="depth")


def test_plan_equals_the_cli(tmp_path):
    """Result.plan gives what `uoais plan` computes from the same JSON."""
    p = uoais.Predictor(threads=2)
    rgb, depth = read_png(OSD / "image_color" / "test42.png"), read_png(OSD / "disparity" / "test42.png")
    r = p(rgb, depth, image="test42.png")
    assert len(r) > 0
    pred = tmp_path / "test42.json"
    pred.write_text(r.to_json())
    for rule in ("graph", "paper"):
        out = tmp_path / f"plan_{rule}.json"
        run = subprocess.run([str(uoais_bin()), "plan", "--predictions", str(pred), "--target", "0", "--rule", rule,
                              "--out", str(out)], capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        cli = json.loads(out.read_text())
        ours = r.plan(0, rule=rule)
        for key in ("target", "target_occluded", "required", "steps"):
            assert ours[key] == cli[key], key
    with pytest.raises(ValueError, match="exactly one of target"):
        r.plan()
    with pytest.raises(ValueError, match="rule must be"):
        r.plan(0, rule="nearest")
