#!/usr/bin/env bash
# The shipped model's gallery in docs/models/gallery/: `uoais infer` (no --weights: the shipped
# model) on the real OSD frames of assets/osd_sample, each visualisation scaled to 1440 px wide
# as JPEG (needs ImageMagick's `convert`, Debian package imagemagick), and a summary line per frame.
#
#   bash scripts/model-gallery.sh [path/to/uoais]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${1:-$repo/target/release/uoais}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"$bin" infer --threads 2 --dir "$repo/assets/osd_sample" --out "$tmp"
out="$repo/docs/models/gallery"
mkdir -p "$out"
for png in "$tmp"/*.png; do
    stem="$(basename "$png" .png)"
    convert "$png" -resize 1440x -quality 85 "$out/$stem.jpg"
    python3 - "$tmp/$stem.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
inst = r["instances"]
occ = sum(1 for i in inst if i["occluded"])
print(f'{r["image"]}: {len(inst)} instances ({occ} occluded); scores ' + ", ".join(f'{i["score"]:.2f}' for i in inst[:12]))
PY
done
