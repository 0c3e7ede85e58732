"""UOAIS-Net (unseen object amodal instance segmentation from RGB-D) for Python.

The model runs in Rust (the ``uoais-rs`` library): no torch, no detectron2. The API follows
detectron2's ``DefaultPredictor``::

    import numpy as np, uoais
    p = uoais.Predictor(threads=2)  # the shipped model; or config="rgbd", weights="model_final.pth"
    r = p(rgb, depth)            # rgb: HxWx3 uint8 RGB; depth: HxW uint16 millimetres
    r.boxes, r.scores, r.occluded, r.visible_masks  # numpy arrays, in rgb's pixel frame
    r.to_json()                  # the JSON `uoais infer` writes
    img = uoais.visualize(rgb, depth, r)  # colour | depth | predictions, HxW*3x3 uint8

Depth units: ``uint16`` arrays are millimetres (the OSD/OCID/RealSense convention);
``float32`` arrays need an explicit ``depth_unit`` (``"m"`` for ROS 32FC1, ``"mm"``), as does
any other scale (``depth_unit=0.1`` = 0.1 mm per unit). NaN/inf depth is refused unless
``nan_as_invalid=True`` (then it is "no measurement", as 0 is). Bad input raises ``ValueError``
with the library's message; missing files raise ``FileNotFoundError``.

Inference releases the GIL: Python threads sharing one predictor (or several) run at once.
"""

from __future__ import annotations

import os
from typing import Optional, Tuple, Union

import numpy as np

from . import _native

__all__ = ["Predictor", "Result", "visualize", "encode_png", "__version__"]
__version__: str = _native.__version__

DepthUnit = Union[str, float, None]


def _rgb_buffer(rgb: Optional[np.ndarray], bgr: bool):
    if rgb is None:
        return None
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"rgb must be an HxWx3 array, got shape {a.shape}")
    if a.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8, got {a.dtype}")
    if bgr:
        a = a[:, :, ::-1]
    a = np.ascontiguousarray(a)
    return (a.tobytes(), int(a.shape[0]), int(a.shape[1]))


def _mm_per_unit(dtype: np.dtype, depth_unit: DepthUnit) -> Optional[float]:
    if depth_unit is None:
        if dtype == np.uint16:
            return None
        if dtype.kind == "f":
            raise ValueError(f"{dtype} depth needs an explicit depth_unit: 'm' (metres, e.g. ROS 32FC1) or 'mm'")
        return None
    if isinstance(depth_unit, str):
        unit = depth_unit.strip().lower()
        if unit in ("mm", "millimetres", "millimeters"):
            return None
        if unit in ("m", "metres", "meters"):
            return 1000.0
        raise ValueError(f"depth_unit must be 'mm', 'm' or a positive number of mm per unit, got {depth_unit!r}")
    f = float(depth_unit)
    if not (f > 0 and np.isfinite(f)):
        raise ValueError(f"depth_unit must be 'mm', 'm' or a positive number of mm per unit, got {depth_unit!r}")
    return None if f == 1.0 else f


def _depth_buffer(depth: np.ndarray, depth_unit: DepthUnit):
    if depth is None:
        raise ValueError("depth is required (HxW uint16 millimetres, or float32 with depth_unit)")
    a = np.asarray(depth)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim != 2:
        raise ValueError(f"depth must be an HxW array, got shape {a.shape}")
    scale = _mm_per_unit(a.dtype, depth_unit)
    if a.dtype == np.uint16:
        name = "uint16"
    elif a.dtype == np.uint8:
        name = "uint8"
    elif a.dtype.kind == "f":
        a, name = a.astype(np.float32, copy=False), "float32"
    elif a.dtype.kind in "iu":
        if a.size and (a.min() < 0 or a.max() > 65535):
            raise ValueError(f"{a.dtype} depth values outside 0..65535; pass uint16 millimetres or float32 with depth_unit")
        a, name = a.astype(np.uint16), "uint16"
    else:
        raise ValueError(f"depth dtype {a.dtype} is not supported (uint16 millimetres, or float32 with depth_unit)")
    a = np.ascontiguousarray(a)
    return (a.tobytes(), int(a.shape[0]), int(a.shape[1])), name, scale


class Result:
    """One image's instances (N of them), ordered by descending score.

    boxes (N, 4) float32 x1 y1 x2 y2 pixels (amodal boxes); scores (N,) float32;
    occluded (N,) bool; occlusion_scores (N,) float32; visible_masks, amodal_masks,
    invisible_masks (N, H, W) bool, at ``image_size`` = (H, W): the input's resolution unless
    the prediction was made with ``original_size=False`` (then the network's, 480x640).
    """

    def __init__(self, native: "_native.NativeResult"):
        self._native = native
        h, w = native.image_size
        self.image_size: tuple = (h, w)
        n = len(native)
        self.boxes: np.ndarray = np.asarray(native.boxes, dtype=np.float32).reshape(n, 4)
        self.scores: np.ndarray = np.asarray(native.scores, dtype=np.float32).reshape(n)
        self.occluded: np.ndarray = np.asarray(native.occluded, dtype=bool).reshape(n)
        self.occlusion_scores: np.ndarray = np.asarray(native.occlusion_scores, dtype=np.float32).reshape(n)
        self._masks: dict = {}

    def _mask(self, which: str) -> np.ndarray:
        if which not in self._masks:
            h, w = self.image_size
            raw = self._native.masks(which)
            self._masks[which] = np.frombuffer(raw, dtype=np.uint8).reshape(len(self), h, w).astype(bool)
        return self._masks[which]

    @property
    def visible_masks(self) -> np.ndarray:
        """(N, H, W) bool: the visible part of each instance."""
        return self._mask("visible")

    @property
    def amodal_masks(self) -> np.ndarray:
        """(N, H, W) bool: the whole object, hidden parts included."""
        return self._mask("amodal")

    @property
    def invisible_masks(self) -> np.ndarray:
        """(N, H, W) bool: amodal XOR visible, empty unless occluded."""
        return self._mask("invisible")

    def __len__(self) -> int:
        return len(self._native)

    def __repr__(self) -> str:
        h, w = self.image_size
        return f"uoais.Result({len(self)} instances, {int(self.occluded.sum())} occluded, {w}x{h})"

    def to_json(self) -> str:
        """The saved-predictions JSON `uoais infer` writes for this image (masks as COCO RLE)."""
        return self._native.to_json()

    def plan(self, target: Optional[int] = None, *, point: Optional[Tuple[int, int]] = None, rule: str = "graph") -> dict:
        """Which objects to remove, in which order, before grasping the target (`uoais plan`):
        ``target`` an instance index, or ``point`` an (x, y) pixel of this result's frame;
        ``rule`` "graph" (exactly the target's occluders, leaves first) or "paper" (the nearest
        unoccluded object until the target is free). Returns the plan as a dict: ``steps``
        (instance, order, distance_px, occludes_target), ``required``, ``target_occluded``."""
        import json

        return json.loads(self._native.plan(target, point, rule))


class Predictor:
    """UOAIS-Net loaded once.

    With neither config nor weights: the model shipped with uoais-rs (our own depth-only
    network trained on synthetic scenes, docs/models/README.md; weaker than the official
    checkpoints). config: preset name (``"rgbd"``, ``"depth"``) or a detectron2 YAML file
    (needs weights; weights alone use ``"rgbd"``); weights: the official ``model_final.pth``
    (non-commercial research licence) or a converted ``.safetensors``; device: ``"cpu"`` (or
    ``"cuda"`` in a CUDA build); threads: CPU threads of this process (the first predictor
    sets them; default all cores); score_thresh / nms_thresh: the ROI test thresholds (the
    official scripts' --confidence-threshold sets both); cgnet: CG-Net foreground weights
    (``rgbd_fg.pth``), dropping instances lying less than half on the foreground.
    """

    def __init__(
        self,
        config: Optional[str] = None,
        weights: Optional[Union[str, os.PathLike]] = None,
        device: str = "cpu",
        threads: Optional[int] = None,
        score_thresh: float = 0.5,
        nms_thresh: float = 0.5,
        cgnet: Optional[Union[str, os.PathLike]] = None,
    ):
        self._native = _native.NativePredictor(
            None if config is None else str(config),
            None if weights is None else os.fspath(weights),
            device,
            threads,
            float(score_thresh),
            float(nms_thresh),
            None if cgnet is None else os.fspath(cgnet),
        )
        if threads is not None and self._native.threads != threads:
            import warnings

            warnings.warn(
                f"threads={threads} ignored: this process already runs {self._native.threads} threads "
                "(set by the first Predictor)",
                RuntimeWarning,
                stacklevel=2,
            )

    @property
    def config(self) -> str:
        return self._native.config

    @property
    def input_size(self) -> tuple:
        """(width, height) of the network input."""
        return self._native.input_size

    @property
    def threads(self) -> int:
        return self._native.threads

    def __call__(
        self,
        rgb: Optional[np.ndarray],
        depth: np.ndarray,
        *,
        bgr: bool = False,
        depth_unit: DepthUnit = None,
        nan_as_invalid: bool = False,
        score_thresh: Optional[float] = None,
        nms_thresh: Optional[float] = None,
        original_size: bool = True,
        image: str = "image",
    ) -> Result:
        """Segments one RGB-D frame.

        rgb: HxWx3 uint8, R G B (``bgr=True`` for OpenCV's order), or None for a depth-only
        model; depth: HxW uint16 millimetres, or float32 with ``depth_unit`` ("m", "mm", or mm
        per unit). ``original_size=False`` gives results at the network size (as ``uoais
        infer`` without --original-size); ``image`` is the name written into ``to_json()``.
        """
        rgb_buf = _rgb_buffer(rgb, bgr)
        depth_buf, dtype, scale = _depth_buffer(depth, depth_unit)
        native = self._native.predict(
            rgb_buf,
            depth_buf,
            dtype,
            scale,
            bool(nan_as_invalid),
            None if score_thresh is None else float(score_thresh),
            None if nms_thresh is None else float(nms_thresh),
            bool(original_size),
            str(image),
        )
        return Result(native)


def visualize(
    rgb: Optional[np.ndarray],
    depth: np.ndarray,
    result: Result,
    *,
    bgr: bool = False,
    depth_unit: DepthUnit = None,
    nan_as_invalid: bool = False,
) -> np.ndarray:
    """colour | colour-mapped depth | predictions side by side, as ``uoais infer``'s PNG:
    an (H + 22, 3W, 3) uint8 RGB array (a 22-pixel legend strip under the panels; instances
    labelled with their index and score). Pass the frame the result was computed from (same
    ``bgr``/``depth_unit``)."""
    rgb_buf = _rgb_buffer(rgb, bgr)
    depth_buf, dtype, scale = _depth_buffer(depth, depth_unit)
    raw, h, w = result._native.visualize(rgb_buf, depth_buf, dtype, scale, bool(nan_as_invalid))
    return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3).copy()


def encode_png(image: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 RGB array as PNG file bytes (the encoder `uoais infer` uses)."""
    a = np.ascontiguousarray(np.asarray(image, dtype=np.uint8))
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image must be HxWx3 uint8, got shape {a.shape}")
    return _native.NativeResult.encode_png(a.tobytes(), int(a.shape[0]), int(a.shape[1]))
