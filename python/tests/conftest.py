"""Shared helpers: the repository's fixtures, the `uoais` binary, and a minimal PNG reader and
writer (8-bit RGB, 8/16-bit grey; no Pillow needed)."""

import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tests" / "fixtures" / "tiny_rgbd"
OSD = REPO / "assets" / "osd_sample"


def uoais_bin() -> Path:
    """The CLI built by `cargo build --release` / `cargo test --release` (or $UOAIS_BIN)."""
    p = Path(os.environ.get("UOAIS_BIN", REPO / "target" / "release" / "uoais"))
    if not p.is_file():
        pytest.fail(f"{p} not found: run `cargo build --release` first (or set UOAIS_BIN)")
    return p


def infer(rgb: Path, depth: Path, tmp: Path, *extra: str):
    """`uoais infer` with the tiny model: (JSON text, PNG bytes or None)."""
    out = tmp / "infer"
    cmd = [str(uoais_bin()), "infer", "--threads", "2", "--config", str(TINY / "config.yaml"),
           "--weights", str(TINY / "model_final.pth"), "--rgb", str(rgb), "--depth", str(depth),
           "--out", str(out), *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    stem = rgb.stem
    png = out / f"{stem}.png"
    return (out / f"{stem}.json").read_text(), (png.read_bytes() if png.is_file() else None)


def _unfilter(raw: bytes, h: int, stride: int, bpp: int) -> np.ndarray:
    out = np.zeros((h, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    pos = 0
    for y in range(h):
        ftype = raw[pos]
        line = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=pos + 1).astype(np.int32)
        pos += 1 + stride
        cur = np.zeros(stride, dtype=np.int32)
        if ftype == 0:
            cur = line
        elif ftype == 2:
            cur = (line + prev) & 0xFF
        else:
            for x in range(stride):
                a = cur[x - bpp] if x >= bpp else 0
                b = prev[x]
                c = prev[x - bpp] if x >= bpp else 0
                if ftype == 1:
                    v = line[x] + a
                elif ftype == 3:
                    v = line[x] + ((a + b) >> 1)
                elif ftype == 4:
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    v = line[x] + (a if pa <= pb and pa <= pc else (b if pb <= pc else c))
                else:
                    raise ValueError(f"PNG filter {ftype}")
                cur[x] = v & 0xFF
        out[y] = cur
        prev = cur
    return out


def read_png(path: Path) -> np.ndarray:
    """8-bit RGB -> HxWx3 uint8; 16-bit grey -> HxW uint16; 8-bit grey -> HxW uint8."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    pos, idat = 8, b""
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    assert interlace == 0, "interlaced PNG"
    channels = {0: 1, 2: 3}[ctype]
    bpp = channels * depth // 8
    rows = _unfilter(zlib.decompress(idat), h, w * bpp, bpp)
    if depth == 16:
        return rows.view(">u2").reshape(h, w, channels).astype(np.uint16).squeeze(-1) if channels == 1 else rows.view(">u2").reshape(h, w, channels).astype(np.uint16)
    a = rows.reshape(h, w, channels)
    return a[:, :, 0] if channels == 1 else a


def write_png(path: Path, a: np.ndarray) -> None:
    """HxWx3 uint8 (RGB) or HxW uint16/uint8 (grey), unfiltered."""
    a = np.ascontiguousarray(a)
    h, w = a.shape[:2]
    if a.ndim == 3:
        ctype, depth, rows = 2, 8, a.reshape(h, w * 3)
    elif a.dtype == np.uint16:
        ctype, depth, rows = 0, 16, a.astype(">u2").view(np.uint8).reshape(h, w * 2)
    else:
        ctype, depth, rows = 0, 8, a.astype(np.uint8)
    raw = b"".join(b"\x00" + rows[y].tobytes() for y in range(h))

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0)
    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.fixture(scope="session")
def predictor():
    import uoais

    return uoais.Predictor(config=str(TINY / "config.yaml"), weights=str(TINY / "model_final.pth"), device="cpu", threads=2)


@pytest.fixture(scope="session")
def tiny_frame():
    return read_png(TINY / "rgb.png"), read_png(TINY / "depth.png")
