"""The weights of `uoais bench` (crates/uoais-dev/src/bench/random_weights.rs), value for value,
so the official model times the same network and keeps the same detections as ours.

Per state-dict entry: FrozenBN buffers the identity, biases 0, other weights He-normal
(std sqrt(2 / fan_in) times a per-name gain) from a SplitMix64 stream seeded by FNV-1a of the
name; each value the sum of four 16-bit uniforms, centred and scaled to unit variance, in f32.
Both implementations are checked against tests/fixtures/random_weights.json (the Rust unit test in
random_weights.rs, python/tests/test_official_bench_weights.py here); torch is only needed by
`fill`.
"""
import numpy as np

MASK64 = (1 << 64) - 1


def name_seed(seed, name):
    h = 0xCBF29CE484222325 ^ seed
    for b in name.encode():
        h = ((h ^ b) * 0x100000001B3) & MASK64
    return h


def normals(n, seed):
    u64 = np.uint64
    with np.errstate(over="ignore"):
        z = u64(seed) + np.arange(1, n + 1, dtype=np.uint64) * u64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> u64(30))) * u64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> u64(27))) * u64(0x94D049BB133111EB)
        z ^= z >> u64(31)
    total = sum(((z >> u64(16 * i)) & u64(0xFFFF)).astype(np.uint32) for i in range(4))
    scale = np.float32(np.sqrt(np.float32(3.0))) / np.float32(65536.0)
    return (total.astype(np.float32) - np.float32(131070.0)) * scale


def gain(name):
    if name.endswith(".conv3.weight"):
        return np.float32(0.2)
    if "anchor_deltas" in name or "bbox_pred" in name or "cls_score" in name:
        return np.float32(0.01)
    return np.float32(1.0)


def value(name, shape, seed):
    leaf = name.rsplit(".", 1)[-1]
    if leaf == "running_var":
        return np.ones(shape, np.float32)
    if leaf in ("running_mean", "bias"):
        return np.zeros(shape, np.float32)
    if leaf == "weight" and (".norm." in name or len(shape) == 1):
        return np.ones(shape, np.float32)
    fan_in = max(int(np.prod(shape[1:])), 1)
    std = np.sqrt(np.float32(2.0) / np.float32(fan_in)).astype(np.float32) * gain(name)
    return (normals(int(np.prod(shape)), name_seed(seed, name)) * std).reshape(shape)


def fill(model, seed):
    import torch

    with torch.no_grad():
        for name, t in model.state_dict().items():
            t.copy_(torch.from_numpy(np.ascontiguousarray(value(name, tuple(t.shape), seed), dtype=np.float32)))
