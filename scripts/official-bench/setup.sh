#!/usr/bin/env bash
# Installs the official UOAIS-Net implementation on a CPU-only Linux machine, as the reference of
# the golden fixtures was (tests/fixtures/full_rgbd/README.md): uoais 25eab86 + detectron2 v0.6
# (d1e0456) with their C++ ops built for the CPU, torch 2.0.1 + torchvision 0.15.2, Python 3.11.
#
#   bash scripts/official-bench/setup.sh [DIR]      # default DIR: target/official
#   DIR/venv/bin/python scripts/official-bench/bench.py --root DIR ...   (see bench.py)
#
# The official code and weights are licensed for non-commercial research and education only
# (https://github.com/gist-ailab/uoais, LICENSE.md); this script only downloads and builds them
# for a side-by-side timing, nothing of them enters this repository. Needs git, a C++ compiler,
# network access to GitHub and PyPI; about 3 GB in DIR (torch's PyPI wheel pulls CUDA libraries it
# does not use here) and 5–10 minutes on two cores.
set -euo pipefail

dir=${1:-target/official}
python=${PYTHON:-python3}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)

if [ ! -x "$dir/venv/bin/python" ]; then
    "$python" -m venv "$dir/venv"
fi
pip=("$dir/venv/bin/pip" install --quiet)
# pyfastnoisesimd (training augmentation only) is left out: inference does not import it.
"${pip[@]}" torch==2.0.1 torchvision==0.15.2 numpy==1.26.4 opencv-python-headless==4.8.1.78 \
    pycocotools fvcore==0.1.5.post20221221 Pillow==9.5.0 imageio==2.27.0 iopath omegaconf \
    hydra-core termcolor tabulate yacs cloudpickle matplotlib scipy ninja \
    "scikit-image<0.23" shapely rapidfuzz Polygon3

checkout() { # url commit folder [path to leave out]
    if [ ! -d "$3/.git" ]; then
        git clone --quiet --no-checkout "$1" "$3"
        if [ -n "${4:-}" ]; then
            git -C "$3" sparse-checkout set --no-cone '/*' "!/$4/"
        fi
    fi
    git -C "$3" checkout --quiet "$2"
}
# DETECTRON2_GIT / UOAIS_GIT: another clone or mirror of the same repositories (offline machines).
checkout "${DETECTRON2_GIT:-https://github.com/facebookresearch/detectron2}" d1e04565d3bec8719335b88be9e9b961bf3ec464 "$dir/detectron2"
# uoais without imgs/ (README pictures; the workplace's mirror lacks one of their blobs, for which
# git then prints "invalid object" and goes on).
checkout "${UOAIS_GIT:-https://github.com/gist-ailab/uoais}" 25eab869eccf3078561b93e2dd8149669146d2c3 "$dir/uoais" imgs

# CPU builds of the C++ ops: no CUDA_HOME, so both setup.py files leave the CUDA sources out.
export MAX_JOBS=${MAX_JOBS:-2} FORCE_CUDA=0 CUDA_HOME=
(cd "$dir/detectron2" && "$dir/venv/bin/pip" install --quiet --no-build-isolation -e .)
(cd "$dir/uoais" && "$dir/venv/bin/python" setup.py --quiet build develop)
"$dir/venv/bin/python" -c "import sys; sys.path.insert(0, '$dir/uoais'); import detectron2, adet; print('official UOAIS-Net ready in $dir')"
