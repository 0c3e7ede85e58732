#!/usr/bin/env bash
# Prepares this checkout for a call of the workplace's device tool, which sends the working tree
# (tracked and untracked-not-ignored files, plus carried paths) and refuses more than 64 MiB.
# The tree holds ~190 MB of golden fixtures, so one call can take only some of them:
#
#   bash scripts/gpu-bundle.sh tiny_depth        # binary -> gpu/uoais.xz; only tests/fixtures/tiny_depth checked out
#   (device run: command "bash scripts/gpu-check.sh --bin gpu/uoais.xz", carry ["gpu"])
#   bash scripts/gpu-bundle.sh tiny_rgbd:trim train_rgbd   # a trimmed copy of tiny_rgbd in gpu/fixtures/
#                                                 # (no backbone.* / rpn.anchor_deltas.* stage tensors: 29 MiB)
#   bash scripts/gpu-bundle.sh --restore          # every file back (git sparse-checkout disable)
#
# Sizes (2026-12-24): the tree without fixtures 22 MB, of which models/ (the shipped model and its
# training checkpoint, 14.8 MB), docs/ (2.5 MB) and assets/ (2.5 MB) are left out too: the check
# needs none of them (the binary embeds the shipped model; its benches use a synthetic scene),
# which leaves about 2 MB; the CUDA binary 80 MB (13.9 MB as xz), tiny_depth 34.7 MB, tiny_rgbd 62 MB
# (29 MiB trimmed), full_rgbd / full_depth 33 MB, train_rgbd 11 MB (its step needs tiny_rgbd's
# weights). Fixture folders not checked out are listed as missing by gpu-check.sh, which checks
# those present. Exits with 1 when the result is over the limit. Without models/ the tree does
# not build (the shipped model is compiled in), so use the bundled binary, not gpu-check.sh --build.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
if [ "${1:-}" = "--restore" ]; then
    git sparse-checkout disable
    exit 0
fi
[ $# -gt 0 ] || { sed -n '2,16p' "$0"; exit 1; }
bin="${CARGO_TARGET_DIR:-$repo/target/cuda}/release/uoais"
[ -x "$bin" ] || { echo "no CUDA build at $bin: source scripts/cuda-toolkit.sh; cargo build --release --features cuda" >&2; exit 1; }
grep -qx '/gpu/' .git/info/exclude 2>/dev/null || echo '/gpu/' >> .git/info/exclude
mkdir -p gpu
xz -T2 -6 -c "$bin" > gpu/uoais.xz
patterns=('/*' '!/tests/fixtures/*/' '!/models/' '!/docs/' '!/assets/')
rm -rf gpu/fixtures
for f in "$@"; do
    if [ "${f%:trim}" != "$f" ]; then
        python3 scripts/trim-fixture.py "tests/fixtures/${f%:trim}" "gpu/fixtures/${f%:trim}" --drop backbone. --drop rpn.anchor_deltas.
        continue
    fi
    [ -d "tests/fixtures/$f" ] || [ -n "$(git ls-files "tests/fixtures/$f" | head -1)" ] || { echo "no fixture tests/fixtures/$f" >&2; exit 1; }
    patterns+=("/tests/fixtures/$f/")
done
git sparse-checkout set --no-cone "${patterns[@]}"
size=$(( $(git ls-files -z | xargs -0 du -cb 2>/dev/null | tail -1 | cut -f1) + $(du -cb gpu | tail -1 | cut -f1) ))
echo "working tree + gpu/: $(( size / 1048576 )) MiB of the 64 MiB a device call takes"
if [ "$size" -gt $(( 64 * 1048576 )) ]; then
    echo "gpu-bundle.sh: too large for one device call: take fewer fixtures (or NAME:trim)" >&2
    exit 1
fi
