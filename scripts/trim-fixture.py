#!/usr/bin/env python3
"""Writes a trimmed copy of a golden model fixture (layout of tests/fixtures/tiny_rgbd): the
stage tensors of `activations.safetensors` without those whose names start with a --drop
prefix, every other file copied except the optimizer checkpoint (not used by `uoais parity`).
`uoais parity` runs every stage whose inputs remain and lists the rest as "not in fixture", so a
trimmed copy still checks what it keeps — e.g. to fit a device call's 64 MiB (scripts/gpu-bundle.sh).

    python3 scripts/trim-fixture.py tests/fixtures/tiny_rgbd gpu/fixtures/tiny_rgbd --drop backbone. --drop rpn.anchor_deltas.
"""
import argparse
import json
import os
import shutil
import struct
import sys

SKIPPED_FILES = {"model_final_with_optimizer.pth"}


def trim_safetensors(src, dst, drop):
    with open(src, "rb") as f:
        (n,) = struct.unpack("<Q", f.read(8))
        header = json.loads(f.read(n))
        base = 8 + n
        meta = header.pop("__metadata__", None)
        kept, out, offset = {}, [], 0
        # In file order, so the copy reads the source sequentially.
        for name, info in sorted(header.items(), key=lambda kv: kv[1]["data_offsets"][0]):
            if any(name.startswith(p) for p in drop):
                continue
            b, e = info["data_offsets"]
            f.seek(base + b)
            data = f.read(e - b)
            if len(data) != e - b:
                sys.exit(f"{src}: tensor {name} runs past the end of the file")
            kept[name] = {"dtype": info["dtype"], "shape": info["shape"], "data_offsets": [offset, offset + len(data)]}
            out.append(data)
            offset += len(data)
    if meta is not None:
        kept["__metadata__"] = meta
    blob = json.dumps(kept, separators=(",", ":")).encode()
    blob += b" " * (-len(blob) % 8)  # the data section starts 8-byte aligned
    tmp = dst + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(blob)))
        f.write(blob)
        for d in out:
            f.write(d)
    os.replace(tmp, dst)
    return len(header), len(kept) - (meta is not None)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--drop", action="append", default=[], metavar="PREFIX", help="drop the stage tensors whose names start with PREFIX (repeatable)")
    a = ap.parse_args()
    acts = os.path.join(a.src, "activations.safetensors")
    if not os.path.isfile(acts):
        sys.exit(f"{a.src}: no activations.safetensors (not a model fixture)")
    if os.path.abspath(a.src) == os.path.abspath(a.dst):
        sys.exit("the trimmed copy must go to another folder")
    os.makedirs(a.dst, exist_ok=True)
    for entry in sorted(os.listdir(a.src)):
        s, d = os.path.join(a.src, entry), os.path.join(a.dst, entry)
        if entry in SKIPPED_FILES or entry == "activations.safetensors":
            continue
        if os.path.isdir(s):
            shutil.copytree(s, d, dirs_exist_ok=True)
        else:
            shutil.copy2(s, d)
    total, kept = trim_safetensors(acts, os.path.join(a.dst, "activations.safetensors"), a.drop)
    size = sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(a.dst) for f in fs)
    print(f"{a.dst}: {kept} of {total} stage tensors kept, {size / 1048576:.1f} MiB")


if __name__ == "__main__":
    main()
