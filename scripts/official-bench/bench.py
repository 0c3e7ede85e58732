"""Times the official UOAIS-Net by stage, like `uoais bench --stage pipeline --detections N`.

Same frame, same weights (random_weights.py gives `uoais bench`'s RandomWeights value for value),
score threshold 0 and TEST.DETECTIONS_PER_IMAGE N, the official input path of
tools/run_on_OSD.py (resize to INPUT.IMG_SIZE, depth normalised 250–1500 mm, RGB-D concatenated),
torch with --threads threads; min and mean of --iters runs after one warm-up.

    target/official/venv/bin/python scripts/official-bench/bench.py --root target/official \\
        --rgb assets/osd_sample/image_color/learn6.png --depth assets/osd_sample/disparity/learn6.png \\
        --detections 100,20

Run `uoais bench --stage pipeline --rgb … --depth … --detections 100,20` before and after it on
the same machine: absolute times of shared machines drift by tens of per cent between periods.
The official code is for non-commercial research and education only (see setup.sh).
"""
import argparse
import os
import resource
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
STAGES = ["backbone+FPN", "RPN", "box head", "mask heads", "total"]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", default="target/official", help="folder of setup.sh")
    p.add_argument("--config", default="configs/R50_rgbdconcat_mlc_occatmask_hom_concat.yaml",
                   help="official config, relative to the uoais checkout")
    p.add_argument("--rgb", required=True)
    p.add_argument("--depth", required=True, help="16-bit PNG in millimetres")
    p.add_argument("--detections", default="100,20")
    p.add_argument("--iters", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=7, help="as `uoais bench --seed`")
    a = p.parse_args()
    rgb_path, depth_path = os.path.abspath(a.rgb), os.path.abspath(a.depth)
    for f in (rgb_path, depth_path):
        if not os.path.isfile(f):
            sys.exit(f"bench.py: {f} does not exist")
    uoais = os.path.join(os.path.abspath(a.root), "uoais")
    if not os.path.isdir(os.path.join(uoais, "adet")):
        sys.exit(f"bench.py: no official checkout in {uoais}; run scripts/official-bench/setup.sh first")
    sys.path[:0] = [uoais, HERE]
    os.chdir(uoais)

    import cv2
    import imageio
    import numpy as np
    import torch
    from adet.config import get_cfg
    from adet.utils.post_process import DefaultPredictor
    from utils import normalize_depth
    import random_weights

    torch.set_num_threads(a.threads)
    base = get_cfg()
    base.merge_from_file(a.config)
    base.defrost()
    base.MODEL.DEVICE = "cpu"
    base.MODEL.WEIGHTS = ""
    base.MODEL.ROI_HEADS.SCORE_THRESH_TEST = 0.0

    # The official input path, once for every detection count.
    w, h = base.INPUT.IMG_SIZE
    rgb = cv2.resize(cv2.imread(rgb_path), (w, h))
    depth = imageio.imread(depth_path).astype(np.float32)
    depth = cv2.resize(normalize_depth(depth), (w, h), interpolation=cv2.INTER_NEAREST)
    frame = depth if base.INPUT.DEPTH_ONLY else np.concatenate([rgb, depth], -1)

    for n in [int(x) for x in a.detections.split(",")]:
        cfg = base.clone()
        cfg.TEST.DETECTIONS_PER_IMAGE = n
        predictor = DefaultPredictor(cfg)
        model = predictor.model
        random_weights.fill(model, a.seed)

        times = {}

        def timed(obj, name, stage):
            inner = getattr(obj, name)

            def run(*args, **kwargs):
                t = time.perf_counter()
                out = inner(*args, **kwargs)
                times[stage] = times.get(stage, 0.0) + time.perf_counter() - t
                return out

            setattr(obj, name, run)

        timed(model.backbone, "forward", "backbone+FPN")
        timed(model.proposal_generator, "forward", "RPN")
        timed(model.roi_heads, "_forward_box", "box head")
        timed(model.roi_heads, "_forward_masks", "mask heads")

        runs = []
        with torch.no_grad():
            for i in range(a.iters + 1):
                times.clear()
                t, c = time.perf_counter(), time.process_time()
                out = predictor(frame)
                times["total"] = time.perf_counter() - t
                times["cpu"] = time.process_time() - c
                if i > 0:
                    runs.append(dict(times))
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"official {os.path.basename(a.config)}: {len(out['instances'])} detections (asked {n}), "
              f"{a.iters} iterations after a warm-up, torch {torch.__version__}, {torch.get_num_threads()} threads, "
              f"peak RSS {rss:.0f} MiB")
        print(f"{'stage':16s} {'mean [s]':>9s} {'min [s]':>9s}")
        for stage in STAGES + ["cpu"]:
            v = [r.get(stage, float("nan")) for r in runs]
            print(f"{stage:16s} {sum(v) / len(v):9.3f} {min(v):9.3f}")


if __name__ == "__main__":
    main()
