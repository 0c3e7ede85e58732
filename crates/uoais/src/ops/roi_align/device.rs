//! ROIAlign on a CUDA device. The host resolves every bilinear sample exactly as the CPU op does
//! ([`RoiAlign::all_samples`]: positions, weights, the averaging count) into a flat
//! [`SampleTable`]; the kernels only gather (forward) or scatter (backward) with those weights,
//! in the CPU's order and without FMA contraction, so the device result is the CPU's up to the
//! order of the backward's atomic adds. The table is what the kernels read, and
//! [`SampleTable::gather`] / [`SampleTable::scatter`] are the kernels' loops on the host: the
//! CPU tests check them against the CPU op, so the layout the GPU consumes is tested here.

// Without `cuda` only the tests use the table (they check what a CUDA build launches).
#![cfg_attr(not(feature = "cuda"), allow(dead_code))]

use super::{RoiAlign, RoiSamples};

/// Every sample of every ROI, in the kernels' layout (f32: the device path's dtype).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampleTable {
    /// Per ROI: offset of its image's first channel plane in the flat input.
    pub roi_base: Vec<u32>,
    /// Per ROI: plane size H·W of its level (channel `c` starts at `roi_base + c·plane`).
    pub roi_plane: Vec<u32>,
    /// Per ROI: the divisor of the bin sums (samples per bin, in-bounds or not).
    pub roi_count: Vec<f32>,
    /// Per (ROI, bin), plus one: the range of its samples; bin `g = roi·P² + bin`.
    pub bin_start: Vec<u32>,
    /// Four plane offsets per sample.
    pub pos: Vec<u32>,
    /// Four bilinear weights per sample.
    pub weight: Vec<f32>,
    pub channels: usize,
    /// P², bins per ROI.
    pub bins: usize,
}

impl SampleTable {
    pub(super) fn build(op: &RoiAlign) -> candle_core::Result<SampleTable> {
        let rois: Vec<RoiSamples<f32>> = op.all_samples()?;
        let bins = op.output_size * op.output_size;
        let mut t = SampleTable { channels: op.channels, bins, ..Default::default() };
        let total: usize = rois.iter().map(|r| r.samples.len()).sum();
        t.pos.reserve(4 * total);
        t.weight.reserve(4 * total);
        t.bin_start.reserve(rois.len() * bins + 1);
        let u32_of = |v: usize, what: &str| u32::try_from(v).map_err(|_| candle_core::Error::Msg(format!("roi_align on the device: {what} {v} exceeds u32")));
        for rs in &rois {
            let m = &op.maps[rs.level];
            let plane = m.h * m.w;
            t.roi_base.push(u32_of(m.offset + rs.batch * op.channels * plane, "input offset")?);
            t.roi_plane.push(u32_of(plane, "plane size")?);
            t.roi_count.push(rs.count);
            let first = t.pos.len() / 4;
            for b in 0..bins {
                t.bin_start.push(u32_of(first + rs.bin_start[b] as usize, "sample index")?);
            }
            for s in &rs.samples {
                t.pos.extend_from_slice(&s.pos);
                t.weight.extend_from_slice(&s.w);
            }
        }
        t.bin_start.push(u32_of(t.pos.len() / 4, "sample index")?);
        Ok(t)
    }

    pub fn num_rois(&self) -> usize {
        self.roi_base.len()
    }

    /// Output elements, (R, C, P, P): one forward thread each.
    pub fn out_len(&self) -> usize {
        self.num_rois() * self.channels * self.bins
    }

}

/// The kernels' loops on the host, for the tests.
#[cfg(test)]
impl SampleTable {
    /// (roi, channel plane offset, first and end sample) of output element `i`.
    fn element(&self, i: usize) -> (usize, usize, usize, usize) {
        let bin = i % self.bins;
        let rc = i / self.bins;
        let (r, ch) = (rc / self.channels, rc % self.channels);
        let g = r * self.bins + bin;
        let base = self.roi_base[r] as usize + ch * self.roi_plane[r] as usize;
        (r, base, self.bin_start[g] as usize, self.bin_start[g + 1] as usize)
    }

    /// The forward kernel's loop for every element, on the host.
    pub fn gather(&self, input: &[f32]) -> Vec<f32> {
        (0..self.out_len())
            .map(|i| {
                let (r, base, s0, s1) = self.element(i);
                let mut acc = 0f32;
                for s in s0..s1 {
                    let (p, w) = (&self.pos[4 * s..4 * s + 4], &self.weight[4 * s..4 * s + 4]);
                    let v = |t: usize| input[base + p[t] as usize];
                    acc += w[0] * v(0) + w[1] * v(1) + w[2] * v(2) + w[3] * v(3);
                }
                acc / self.roi_count[r]
            })
            .collect()
    }

    /// The backward kernel's loop for every element, on the host (sequential adds where the
    /// device adds atomically).
    pub fn scatter(&self, grad_out: &[f32], input_len: usize) -> Vec<f32> {
        let mut g = vec![0f32; input_len];
        for (i, &go) in grad_out.iter().enumerate().take(self.out_len()) {
            let (r, base, s0, s1) = self.element(i);
            for s in s0..s1 {
                for t in 0..4 {
                    g[base + self.pos[4 * s + t] as usize] += go * self.weight[4 * s + t] / self.roi_count[r];
                }
            }
        }
        g
    }
}

/// The kernels, compiled at first use by NVRTC with `--fmad=false` (the CPU op multiplies and
/// adds separately). One thread per output element (ROI, channel, bin).
pub const KERNELS: &str = r#"
extern "C" __global__ void roi_align_fwd(
    const float* input, const unsigned* roi_base, const unsigned* roi_plane, const float* roi_count,
    const unsigned* bin_start, const unsigned* pos, const float* weight,
    float* out, unsigned n_out, unsigned channels, unsigned bins)
{
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n_out) return;
    unsigned bin = i % bins, rc = i / bins, ch = rc % channels, r = rc / channels, g = r * bins + bin;
    const float* img = input + roi_base[r] + (size_t)ch * roi_plane[r];
    float acc = 0.0f;
    for (unsigned s = bin_start[g]; s < bin_start[g + 1]; ++s) {
        const unsigned* p = pos + 4 * (size_t)s;
        const float* w = weight + 4 * (size_t)s;
        acc += w[0] * img[p[0]] + w[1] * img[p[1]] + w[2] * img[p[2]] + w[3] * img[p[3]];
    }
    out[i] = acc / roi_count[r];
}

extern "C" __global__ void roi_align_bwd(
    const float* grad_out, const unsigned* roi_base, const unsigned* roi_plane, const float* roi_count,
    const unsigned* bin_start, const unsigned* pos, const float* weight,
    float* grad_in, unsigned n_out, unsigned channels, unsigned bins)
{
    unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n_out) return;
    unsigned bin = i % bins, rc = i / bins, ch = rc % channels, r = rc / channels, g = r * bins + bin;
    float* img = grad_in + roi_base[r] + (size_t)ch * roi_plane[r];
    float go = grad_out[i], count = roi_count[r];
    for (unsigned s = bin_start[g]; s < bin_start[g + 1]; ++s) {
        for (unsigned t = 0; t < 4; ++t) {
            atomicAdd(&img[pos[4 * (size_t)s + t]], go * weight[4 * (size_t)s + t] / count);
        }
    }
}
"#;

#[cfg(feature = "cuda")]
mod launch {
    use super::{SampleTable, KERNELS};
    use candle_core::cuda_backend::cudarc::driver::{CudaSlice, LaunchConfig, PushKernelArg};
    use candle_core::cuda_backend::cudarc::nvrtc::{compile_ptx_with_opts, CompileOptions};
    use candle_core::cuda_backend::{CudaStorageSlice, WrapErr};
    use candle_core::backend::BackendStorage;
    use candle_core::{CudaDevice, CudaStorage, Layout, Result};
    use std::sync::OnceLock;

    const MODULE: &str = "uoais_roi_align";

    fn ptx() -> Result<&'static str> {
        static PTX: OnceLock<std::result::Result<String, String>> = OnceLock::new();
        let compiled = PTX.get_or_init(|| {
            let opts = CompileOptions { fmad: Some(false), name: Some("roi_align.cu".into()), ..Default::default() };
            compile_ptx_with_opts(KERNELS, opts).map(|p| p.to_src()).map_err(|e| format!("{e:?}"))
        });
        compiled.as_deref().map_err(|e| candle_core::Error::Msg(format!("roi_align: NVRTC could not compile the kernels: {e}")))
    }

    /// The table's arrays on the device.
    struct DeviceTable {
        roi_base: CudaSlice<u32>,
        roi_plane: CudaSlice<u32>,
        roi_count: CudaSlice<f32>,
        bin_start: CudaSlice<u32>,
        pos: CudaSlice<u32>,
        weight: CudaSlice<f32>,
    }

    impl DeviceTable {
        fn upload(dev: &CudaDevice, t: &SampleTable) -> Result<DeviceTable> {
            // cudarc refuses empty copies: pad the (possibly empty) sample arrays.
            let nonempty_u32 = |v: &[u32]| if v.is_empty() { vec![0u32] } else { v.to_vec() };
            let nonempty_f32 = |v: &[f32]| if v.is_empty() { vec![0f32] } else { v.to_vec() };
            Ok(DeviceTable {
                roi_base: dev.clone_htod(&nonempty_u32(&t.roi_base))?,
                roi_plane: dev.clone_htod(&nonempty_u32(&t.roi_plane))?,
                roi_count: dev.clone_htod(&nonempty_f32(&t.roi_count))?,
                bin_start: dev.clone_htod(&nonempty_u32(&t.bin_start))?,
                pos: dev.clone_htod(&nonempty_u32(&t.pos))?,
                weight: dev.clone_htod(&nonempty_f32(&t.weight))?,
            })
        }
    }

    fn f32_input<'a>(s: &'a CudaStorage, l: &Layout, what: &str) -> Result<candle_core::cuda_backend::cudarc::driver::CudaView<'a, f32>> {
        let CudaStorageSlice::F32(slice) = &s.slice else { candle_core::bail!("{what} on the device needs f32, got {:?}", s.dtype()) };
        match l.contiguous_offsets() {
            Some((a, b)) => Ok(slice.slice(a..b)),
            None => candle_core::bail!("{what}: input not contiguous"),
        }
    }

    fn run(dev: &CudaDevice, kernel: &str, t: &SampleTable, src: &candle_core::cuda_backend::cudarc::driver::CudaView<'_, f32>, dst: &mut CudaSlice<f32>) -> Result<()> {
        let n = t.out_len();
        if n == 0 {
            return Ok(());
        }
        let d = DeviceTable::upload(dev, t)?;
        let func = dev.get_or_load_custom_func(kernel, MODULE, ptx()?)?;
        let (n_u, c, bins) = (n as u32, t.channels as u32, t.bins as u32);
        let mut b = func.builder();
        b.arg(src);
        b.arg(&d.roi_base);
        b.arg(&d.roi_plane);
        b.arg(&d.roi_count);
        b.arg(&d.bin_start);
        b.arg(&d.pos);
        b.arg(&d.weight);
        b.arg(dst);
        b.arg(&n_u);
        b.arg(&c);
        b.arg(&bins);
        // SAFETY: every index the kernels compute lies in the buffers: the table was built for
        // this op's input layout (checked by the CPU tests of `gather` / `scatter`).
        unsafe { b.launch(LaunchConfig::for_num_elems(n_u)) }.w()?;
        Ok(())
    }

    /// Forward on the device: (R, C, P, P) from the flat input.
    pub fn forward(t: &SampleTable, s: &CudaStorage, l: &Layout) -> Result<CudaStorage> {
        let dev = s.device.clone();
        let src = f32_input(s, l, "roi_align")?;
        // SAFETY: the kernel writes every element.
        let mut out = unsafe { dev.alloc::<f32>(t.out_len().max(1))? };
        run(&dev, "roi_align_fwd", t, &src, &mut out)?;
        Ok(CudaStorage { slice: CudaStorageSlice::F32(out), device: dev })
    }

    /// Backward on the device: the input gradient (zero where no sample reads).
    pub fn backward(t: &SampleTable, input_len: usize, s: &CudaStorage, l: &Layout) -> Result<CudaStorage> {
        let dev = s.device.clone();
        let grad = f32_input(s, l, "roi_align backward")?;
        let mut out = dev.alloc_zeros::<f32>(input_len.max(1))?;
        run(&dev, "roi_align_bwd", t, &grad, &mut out)?;
        Ok(CudaStorage { slice: CudaStorageSlice::F32(out), device: dev })
    }
}

#[cfg(feature = "cuda")]
pub use launch::{backward, forward};

#[cfg(test)]
mod tests {
    use super::super::{MapSpec, RoiAlign};
    use super::SampleTable;

    /// Two levels, two images, three channels; ROIs inside, across the border, degenerate and
    /// with both sampling modes.
    fn op(sampling_ratio: usize, aligned: bool) -> (RoiAlign, Vec<f32>) {
        let (n, c) = (2, 3);
        let sizes = [(12usize, 16usize, 0.25f32), (6, 8, 0.125)];
        let mut maps = Vec::new();
        let mut offset = 0;
        for &(h, w, scale) in &sizes {
            maps.push(MapSpec { offset, h, w, scale });
            offset += n * c * h * w;
        }
        let input: Vec<f32> = (0..offset).map(|i| ((i * 37 % 101) as f32 - 50.0) / 7.0).collect();
        let rois = vec![
            [0.0, 4.0, 4.0, 40.0, 30.0],
            [1.0, -10.0, 2.0, 20.0, 60.0],
            [1.0, 30.0, 30.0, 30.5, 30.2],
            [0.0, 0.0, 0.0, 63.0, 47.0],
            [1.0, 50.0, 40.0, 70.0, 55.0],
        ];
        let levels = vec![0, 0, 1, 1, 0];
        (RoiAlign { rois, levels, maps, batch: n, channels: c, output_size: 3, sampling_ratio, aligned }, input)
    }

    #[test]
    fn the_kernel_loops_on_the_table_equal_the_cpu_op_bit_for_bit() {
        for (ratio, aligned) in [(0, true), (2, true), (0, false)] {
            let (op, input) = op(ratio, aligned);
            let t = SampleTable::build(&op).unwrap();
            assert_eq!(t.out_len(), op.out_shape().elem_count());
            assert_eq!(*t.bin_start.last().unwrap() as usize * 4, t.pos.len());
            let cpu = op.forward::<f32>(&input).unwrap();
            let gathered = t.gather(&input);
            assert_eq!(cpu, gathered, "forward, sampling {ratio}, aligned {aligned}");
            let grad_out: Vec<f32> = (0..t.out_len()).map(|i| ((i * 13 % 29) as f32 - 14.0) / 3.0).collect();
            let cpu_grad = op.backward::<f32>(&grad_out).unwrap();
            assert_eq!(cpu_grad, t.scatter(&grad_out, op.input_len()), "backward, sampling {ratio}, aligned {aligned}");
            assert!(cpu_grad.iter().any(|&g| g != 0.0));
        }
    }

    #[test]
    fn every_index_the_kernels_compute_is_inside_the_input() {
        let (op, input) = op(0, true);
        let t = SampleTable::build(&op).unwrap();
        for r in 0..t.num_rois() {
            let last_plane_end = t.roi_base[r] as usize + t.channels * t.roi_plane[r] as usize;
            assert!(last_plane_end <= input.len());
        }
        assert!(t.pos.iter().enumerate().all(|(k, &p)| p < t.roi_plane[roi_of_sample(&t, k / 4)]));
    }

    fn roi_of_sample(t: &SampleTable, s: usize) -> usize {
        let g = t.bin_start.partition_point(|&b| b as usize <= s) - 1;
        g / t.bins
    }
}
