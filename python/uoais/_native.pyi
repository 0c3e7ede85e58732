"""Type stubs of the Rust extension `uoais._native` (use the `uoais` module's wrappers)."""

from typing import Optional, Tuple

# (row-major bytes, height, width)
Buf = Tuple[bytes, int, int]

__version__: str

class NativePredictor:
    def __init__(
        self,
        config: Optional[str] = None,
        weights: Optional[str] = None,
        device: str = "cpu",
        threads: Optional[int] = None,
        score_thresh: float = 0.5,
        nms_thresh: float = 0.5,
        cgnet: Optional[str] = None,
    ) -> None: ...
    @property
    def config(self) -> str: ...
    @property
    def threads(self) -> int: ...
    @property
    def input_size(self) -> Tuple[int, int]: ...
    @property
    def needs_rgb(self) -> bool: ...
    @property
    def thresholds(self) -> Tuple[float, float]: ...
    def predict(
        self,
        rgb: Optional[Buf],
        depth: Buf,
        depth_dtype: str,
        mm_per_unit: Optional[float],
        nan_as_invalid: bool,
        score_thresh: Optional[float],
        nms_thresh: Optional[float],
        original_size: bool,
        image: str,
    ) -> NativeResult: ...

class NativeResult:
    def __len__(self) -> int: ...
    @property
    def image_size(self) -> Tuple[int, int]: ...
    @property
    def image(self) -> str: ...
    @property
    def boxes(self) -> list[Tuple[float, float, float, float]]: ...
    @property
    def scores(self) -> list[float]: ...
    @property
    def occluded(self) -> list[bool]: ...
    @property
    def occlusion_scores(self) -> list[float]: ...
    def masks(self, which: str) -> bytes: ...
    def plan(self, target: Optional[int] = None, point: Optional[Tuple[int, int]] = None, rule: str = "graph") -> str: ...
    def to_json(self) -> str: ...
    def visualize(
        self,
        rgb: Optional[Buf],
        depth: Optional[Buf],
        depth_dtype: str,
        mm_per_unit: Optional[float],
        nan_as_invalid: bool,
    ) -> Tuple[bytes, int, int]: ...
    @staticmethod
    def encode_png(rgb: bytes, height: int, width: int) -> bytes: ...
