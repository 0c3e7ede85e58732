# Source this file to build uoais-rs with CUDA on a machine that has no GPU and no system CUDA:
#
#   source scripts/cuda-toolkit.sh            # installs once into target/cuda-toolkit, then exports
#   cargo build --release --features cuda     # (CARGO_TARGET_DIR=target/cuda: keeps the CPU build)
#
# What and why: NVIDIA's CUDA 13.0 wheels from PyPI (nvcc, the crt and cccl headers, the runtime,
# NVVM; cuBLAS, cuRAND and NVRTC, which candle links). PyPI is the one registry here with a full
# `nvcc` that the pinned cudarc (0.19: CUDA 12.0-13.4) accepts: the CUDA 12 wheels carry only
# ptxas, and Debian bookworm's nvidia-cuda-toolkit is 11.8, which cudarc 0.19 has no bindings for.
# 13.0 rather than the newest 13.x because the PTX that candle's kernels are compiled to must be
# loadable by the GPU machine's driver: CUDA 13.0 PTX needs driver branch R580 or newer; every
# later 13.x raises that floor. The driver library itself (libcuda) comes with the GPU's driver;
# for linking on a machine without one, a stub with the entry points cudarc references is built.
#
# Variables it reads: UOAIS_CUDA_PREFIX (install folder, default <repo>/target/cuda-toolkit),
# CUDA_COMPUTE_CAP (default 90 = H100; 80 = A100, 89 = L4/RTX 40xx), UOAIS_CUDNN=1 (also cuDNN,
# for `--features cudnn`). It exports CUDA_ROOT/CUDA_HOME/CUDA_PATH, PATH, LIBRARY_PATH,
# LD_LIBRARY_PATH, CUDA_COMPUTE_CAP and CARGO_TARGET_DIR (default <repo>/target/cuda).

_uoais_cuda_main() {
    local here repo prefix root py
    here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
    repo="$(dirname "$here")"
    prefix="${UOAIS_CUDA_PREFIX:-$repo/target/cuda-toolkit}"
    root="$prefix/nvidia/cu13"
    py="${PYTHON:-python3}"
    local wheels=(
        "nvidia-cuda-nvcc==13.0.*" "nvidia-cuda-crt==13.0.*" "nvidia-nvvm==13.0.*"
        "nvidia-cuda-cccl==13.0.*" "nvidia-cuda-runtime==13.0.*" "nvidia-cuda-nvrtc==13.0.*"
        "nvidia-cublas==13.0.*" "nvidia-curand==10.4.0.*"
    )
    if [ "${UOAIS_CUDNN:-0}" = 1 ]; then
        wheels+=("nvidia-cudnn-cu13==9.*")
    fi
    if [ ! -x "$root/bin/nvcc" ] || [ "${UOAIS_CUDNN:-0}" = 1 -a ! -d "$prefix/nvidia/cudnn" ]; then
        echo "cuda-toolkit.sh: installing the CUDA 13.0 wheels into $prefix" >&2
        "$py" -m pip install --quiet --no-deps --upgrade --target "$prefix" "${wheels[@]}" || return 1
    fi
    chmod +x "$root"/bin/* "$root"/nvvm/bin/* 2>/dev/null

    # The linker wants the unversioned names the wheels leave out.
    local lib so
    for lib in "$root"/lib/lib*.so.* "$prefix"/nvidia/cudnn/lib/lib*.so.*; do
        [ -e "$lib" ] || continue
        so="${lib%%.so.*}.so"
        [ -e "$so" ] || ln -s "$(basename "$lib")" "$so"
    done
    _uoais_cuda_driver_stub "$root" || return 1

    export CUDA_ROOT="$root" CUDA_HOME="$root" CUDA_PATH="$root"
    export PATH="$root/bin:$PATH"
    export LIBRARY_PATH="$root/lib:$root/lib/stubs${prefix:+:$prefix/nvidia/cudnn/lib}${LIBRARY_PATH:+:$LIBRARY_PATH}"
    # At run time the real libcuda (the driver's) must win over the stub: stubs are not on it.
    export LD_LIBRARY_PATH="$root/lib:$prefix/nvidia/cudnn/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    export CUDA_COMPUTE_CAP="${CUDA_COMPUTE_CAP:-90}"
    export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target/cuda}"
    if [ -d "$prefix/nvidia/cudnn" ]; then
        export CUDNN_LIB="$prefix/nvidia/cudnn/lib" CUDNN_INCLUDE_DIR="$prefix/nvidia/cudnn/include"
    fi
    echo "cuda-toolkit.sh: $("$root/bin/nvcc" --version | tail -1); compute capability $CUDA_COMPUTE_CAP; CARGO_TARGET_DIR=$CARGO_TARGET_DIR" >&2
}

# libcuda.so for linking only: every cu* entry point the pinned cudarc declares, as an empty
# function, under the driver's soname. Never on LD_LIBRARY_PATH (the driver provides the real one).
_uoais_cuda_driver_stub() {
    local root="$1" stubs="$1/lib/stubs" sys
    [ -e "$stubs/libcuda.so" ] && return 0
    sys="$(ls -d "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/cudarc-0.19.*/src/driver/sys/mod.rs 2>/dev/null | tail -1)"
    if [ -z "$sys" ]; then
        echo "cuda-toolkit.sh: cudarc's sources are not in the cargo registry yet: run \`cargo fetch\` first" >&2
        return 1
    fi
    mkdir -p "$stubs"
    grep -o 'fn cu[A-Z][A-Za-z0-9_]*(' "$sys" | sed 's/^fn \(.*\)($/\1/' | sort -u \
        | sed 's/.*/int &(void) { return 999; }/' > "$stubs/libcuda_stub.c"
    gcc -shared -fPIC -Wl,-soname,libcuda.so.1 -o "$stubs/libcuda.so" "$stubs/libcuda_stub.c"
}

_uoais_cuda_main
