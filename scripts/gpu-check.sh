#!/usr/bin/env bash
# The GPU check of uoais-rs, on a machine with an NVIDIA GPU: parity on the device with the CPU
# tolerance rules, the inference bench (640x480 RGB-D, 20 and 100 detections: ms per frame by
# stage, peak device memory) and the training bench (full size, batch 2: s/iteration, peak
# memory), ending in one table. Budget: under 8 minutes of device time with a prebuilt binary.
#
#   bash scripts/gpu-check.sh [--bin target/cuda/release/uoais | --bin gpu/uoais.xz] [--build] [--out DIR] [FIXTURE...]
#
# On this workplace's device tool the checkout travels and must stay under 64 MiB: prepare it
# with scripts/gpu-bundle.sh (compressed binary, a subset of the fixtures).
#
# --build compiles first (`source scripts/cuda-toolkit.sh; cargo build --release --features cuda`;
# needs the crates, so not on a machine without network: build elsewhere and pass --bin).
# FIXTURE: golden fixture folders to check (default: those of tests/fixtures present).
#
# Runtime libraries: the driver's libcuda, and CUDA 13 cuBLAS / cuRAND / NVRTC (the `cuda`
# build links them). Where a Python environment holds NVIDIA's cu13 wheels (nvidia-cublas, …),
# their lib folder is put on LD_LIBRARY_PATH; otherwise the system's are used.
set -uo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
bin="$repo/target/cuda/release/uoais"
out="${OUT:-$repo/target/gpu-check}"
build=0
fixtures=()
while [ $# -gt 0 ]; do
    case "$1" in
        --bin) bin="$2"; shift 2 ;;
        --build) build=1; shift ;;
        --out) out="$2"; shift 2 ;;
        -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
        *) fixtures+=("$1"); shift ;;
    esac
done
mkdir -p "$out"
log="$out/gpu-check.log"
: > "$log"
say() { echo "$*" | tee -a "$log"; }

if [ "$build" = 1 ]; then
    # shellcheck source=cuda-toolkit.sh
    source "$here/cuda-toolkit.sh" || exit 1
    t0=$(date +%s)
    (cd "$repo" && cargo build --release --features cuda -p uoais-cli) >>"$log" 2>&1 || { say "build failed (see $log)"; exit 1; }
    say "build: $(( $(date +%s) - t0 )) s"
    bin="$CARGO_TARGET_DIR/release/uoais"
fi
if [[ "$bin" == *.xz ]]; then
    xz -dc "$bin" > "$out/uoais" && chmod +x "$out/uoais" && bin="$out/uoais"
fi
[ -x "$bin" ] || { say "no uoais binary at $bin (build with --build, or pass --bin)"; exit 1; }

# cu13 libraries of a Python environment (PyTorch's, on the GPU machines here).
pylib="$(python3 -c 'import nvidia, os; p = os.path.join(list(nvidia.__path__)[0], "cu13", "lib"); print(p if os.path.isdir(p) else "")' 2>/dev/null)"
if [ -n "$pylib" ]; then
    export LD_LIBRARY_PATH="$pylib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi
if ! command -v nvidia-smi >/dev/null; then
    say "nvidia-smi not found: this is not a GPU machine"; exit 1
fi
say "$(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader)"
say "binary: $bin ($(du -h "$bin" | cut -f1)); libraries from ${pylib:-the system}"
if ! ldd "$bin" | grep -q libcublas; then
    say "warning: $bin does not link cuBLAS: is it a --features cuda build?"
fi
missing="$(ldd "$bin" | grep 'not found')"
[ -z "$missing" ] || { say "missing libraries:"; say "$missing"; exit 1; }

# Peak device memory of one command: nvidia-smi sampled every 50 ms while it runs.
peak_mem() {
    local samples="$out/mem.$$" pid peak rc
    nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 50 > "$samples" 2>/dev/null &
    pid=$!
    "$@"; rc=$?
    kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null
    peak="$(sort -n "$samples" | tail -1)"
    rm -f "$samples"
    echo "peak device memory: ${peak:-?} MiB (whole GPU, this process the only user)"
    return $rc
}

status=0
rows=()
row() { rows+=("$(printf '| %-42s | %-48s |' "$1" "$2")"); }

# 1. Parity on the device: every stage fed the reference's inputs, end-to-end matching.
if [ ${#fixtures[@]} -eq 0 ]; then
    for f in tiny_rgbd tiny_depth full_rgbd full_depth; do
        if [ -f "$repo/tests/fixtures/$f/activations.safetensors" ]; then
            fixtures+=("$repo/tests/fixtures/$f")
        elif [ -f "$repo/gpu/fixtures/$f/activations.safetensors" ]; then
            fixtures+=("$repo/gpu/fixtures/$f")   # a trimmed copy (gpu-bundle.sh NAME:trim)
        else
            row "parity $f (cuda)" "not checked out (scripts/gpu-bundle.sh)"
        fi
    done
fi
for f in "${fixtures[@]}"; do
    name="$(basename "$f")"
    if "$bin" parity "$f" --device cuda > "$out/parity_$name.txt" 2>&1; then
        row "parity $name (cuda)" "$(grep -c ' ok' "$out/parity_$name.txt") checks ok"
    else
        status=1
        row "parity $name (cuda)" "FAILED: $(tail -1 "$out/parity_$name.txt" | cut -c1-40)"
    fi
done
step="$repo/tests/fixtures/train_rgbd"
model="$repo/tests/fixtures/tiny_rgbd"
[ -f "$model/model_final.pth" ] || model="$repo/gpu/fixtures/tiny_rgbd"
if [ -d "$step" ] && [ -f "$model/model_final.pth" ]; then
    if "$bin" parity "$model" --train "$step" --device cuda > "$out/parity_train_step.txt" 2>&1; then
        row "training step parity (cuda)" "ok"
    else
        status=1
        row "training step parity (cuda)" "FAILED (see parity_train_step.txt)"
    fi
fi

# 2. Inference: full-size RGB-D at 640x480, forced detections (one model, both counts).
f="$out/bench_infer.txt"
peak_mem "$bin" bench --device cuda --preset rgbd --detections 20,100 --iters 10 > "$f" 2>&1 || status=1
for det in 20 100; do
    col=$([ "$det" = 20 ] && echo 2 || echo 3)
    ms="$(grep -A8 '^stage \[s, min\]' "$f" | grep '^total' | awk -v c="$col" '{printf "%.1f ms/frame (min)", 1000*$c}')"
    row "inference rgbd 640x480, $det detections" "${ms:-FAILED}"
done
row "inference peak memory" "$(tail -1 "$f")"

# 3. Training: full size, batch 2.
f="$out/bench_train.txt"
peak_mem "$bin" bench --device cuda --preset rgbd --stage train --batch 2 --iters 5 > "$f" 2>&1 || status=1
row "training rgbd 640x480, batch 2" "$(grep -E '^(iteration|total)' "$f" | head -1 | tr -s ' ' | cut -c1-40); $(tail -1 "$f")"

{
    echo
    echo "| check | result |"
    echo "|---|---|"
    printf '%s\n' "${rows[@]}"
    echo
    echo "stage tables: $out/bench_infer.txt, bench_train.txt; parity reports: $out/parity_*.txt"
} | tee -a "$log"
exit $status
