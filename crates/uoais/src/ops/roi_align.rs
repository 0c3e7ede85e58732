//! ROIAlign (torchvision `roi_align`, the op behind detectron2's `ROIAlignV2`) as a candle
//! custom op with a backward pass.
//!
//! The arithmetic follows torchvision's CPU kernel operation for operation (spec §6): box corners
//! scaled and shifted by −0.5 when `aligned`, no minimum ROI size of 1 when aligned, an adaptive
//! grid of `ceil(roi / P)` samples per bin when `sampling_ratio` is 0, `count = max(gh·gw, 1)`,
//! and the bilinear boundary rules (samples beyond one pixel outside the map read 0, samples in
//! the last row/column clamp to it). The ROIs are constants of the op: only the feature maps get
//! a gradient, which is the scatter-add of the same bilinear weights.
//!
//! One op can pool from several maps at once (the FPN levels, each ROI from its own level): the
//! maps travel as one flat tensor, so the pooler writes its output in box order directly instead
//! of pooling per level and permuting rows afterwards.
//!
//! Both passes first resolve every sample of a ROI into four plane offsets and weights, shared by
//! all channels. The forward pass gathers from a channels-last copy of the map, so each sample is
//! four contiguous C-vectors; the backward pass scatters one (image, channel) plane per task, in
//! ROI order (deterministic, no atomics).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp1, DType, Device, Layout, Shape, Tensor};
use super::contiguous_slice;
use rayon::prelude::*;

pub(crate) mod device;

/// Refuses ROIs whose sampling grid would be absurd (a non-clipped, exploded box): torchvision
/// would simply run for a very long time.
const MAX_SAMPLES_PER_BIN: i64 = 1 << 16;

/// Pools `rois` (`[batch_index, x1, y1, x2, y2]` in input pixels) from `input` (N, C, H, W) into
/// (R, C, P, P). Differentiable with respect to `input`. Runs on the CPU; tensors on another
/// device are copied there and back (the copies are differentiable too).
pub fn roi_align(
    input: &Tensor,
    rois: &[[f32; 5]],
    output_size: usize,
    spatial_scale: f32,
    sampling_ratio: usize,
    aligned: bool,
) -> candle_core::Result<Tensor> {
    let levels = vec![0; rois.len()];
    roi_align_levels(std::slice::from_ref(input), &[spatial_scale], rois, &levels, output_size, sampling_ratio, aligned)
}

/// [`roi_align`] with the ROIs given as an (R, 5) tensor.
pub fn roi_align_tensor(
    input: &Tensor,
    rois: &Tensor,
    output_size: usize,
    spatial_scale: f32,
    sampling_ratio: usize,
    aligned: bool,
) -> candle_core::Result<Tensor> {
    let (_, five) = rois.dims2()?;
    if five != 5 {
        candle_core::bail!("roi_align: rois must be (R, 5), got {:?}", rois.dims());
    }
    let rows = rois.to_dtype(DType::F32)?.to_vec2::<f32>()?;
    let rois: Vec<[f32; 5]> = rows.into_iter().map(|r| [r[0], r[1], r[2], r[3], r[4]]).collect();
    roi_align(input, &rois, output_size, spatial_scale, sampling_ratio, aligned)
}

/// ROI `i` pooled from `maps[levels[i]]` (scale `scales[levels[i]]`); all maps (N, C, H_l, W_l)
/// with the same N and C. Output (R, C, P, P) in ROI order, differentiable w.r.t. every map.
pub fn roi_align_levels(
    maps: &[Tensor],
    scales: &[f32],
    rois: &[[f32; 5]],
    levels: &[usize],
    output_size: usize,
    sampling_ratio: usize,
    aligned: bool,
) -> candle_core::Result<Tensor> {
    if maps.is_empty() || maps.len() != scales.len() {
        candle_core::bail!("roi_align: {} maps for {} scales", maps.len(), scales.len());
    }
    if levels.len() != rois.len() {
        candle_core::bail!("roi_align: {} levels for {} rois", levels.len(), rois.len());
    }
    if output_size == 0 {
        candle_core::bail!("roi_align: output_size must be positive");
    }
    let (n, c, _, _) = maps[0].dims4()?;
    let dtype = maps[0].dtype();
    if !matches!(dtype, DType::F32 | DType::F64) {
        candle_core::bail!("roi_align: input must be f32 or f64, got {dtype:?}");
    }
    let mut specs = Vec::with_capacity(maps.len());
    let mut offset = 0;
    for (m, &scale) in maps.iter().zip(scales) {
        let (mn, mc, h, w) = m.dims4()?;
        if (mn, mc) != (n, c) || m.dtype() != dtype {
            candle_core::bail!("roi_align: maps {:?} and {:?} ({dtype:?}) do not stack", maps[0].dims(), m.dims());
        }
        specs.push(MapSpec { offset, h, w, scale });
        offset += n * c * h * w;
    }
    for (i, (r, &l)) in rois.iter().zip(levels).enumerate() {
        if r.iter().any(|v| !v.is_finite()) {
            candle_core::bail!("roi_align: roi {i} has a non-finite value {r:?}");
        }
        if r[0] < 0.0 || r[0].fract() != 0.0 || r[0] as usize >= n {
            candle_core::bail!("roi_align: roi {i} has batch index {} outside 0..{n}", r[0]);
        }
        let spec = specs.get(l).ok_or_else(|| candle_core::Error::Msg(format!("roi_align: roi {i} has level {l} of {}", maps.len())))?;
        if spec.h == 0 || spec.w == 0 {
            candle_core::bail!("roi_align: roi {i} pools from an empty map {:?}", maps[l].dims());
        }
    }
    let device = maps[0].device().clone();
    // f32 on a CUDA device stays there (device kernels over a host-built sample table); other
    // devices and dtypes take a host round trip.
    let on_device = cfg!(feature = "cuda") && device.is_cuda() && dtype == DType::F32;
    let staged = |m: &Tensor| if on_device { Ok(m.clone()) } else { m.to_device(&Device::Cpu) };
    let flat = if maps.len() == 1 {
        staged(&maps[0])?.flatten_all()?
    } else {
        let parts = maps.iter().map(|m| staged(m)?.flatten_all()).collect::<candle_core::Result<Vec<_>>>()?;
        Tensor::cat(&parts, 0)?
    };
    let op = RoiAlign {
        rois: rois.to_vec(),
        levels: levels.to_vec(),
        maps: specs,
        batch: n,
        channels: c,
        output_size,
        sampling_ratio,
        aligned,
    };
    let out = flat.contiguous()?.apply_op1(op)?;
    if device.is_cpu() || on_device {
        Ok(out)
    } else {
        out.to_device(&device)
    }
}

/// Where one map lies in the flat input, and its size and scale.
#[derive(Debug, Clone, Copy)]
struct MapSpec {
    offset: usize,
    h: usize,
    w: usize,
    scale: f32,
}

/// The op: ROIs, the map each is pooled from, and the pooling parameters.
#[derive(Debug, Clone)]
struct RoiAlign {
    rois: Vec<[f32; 5]>,
    levels: Vec<usize>,
    maps: Vec<MapSpec>,
    batch: usize,
    channels: usize,
    output_size: usize,
    /// Samples per bin along each axis; 0 = adaptive `ceil(roi_size / output_size)`.
    sampling_ratio: usize,
    /// `true` = ROIAlignV2 (half-pixel offset).
    aligned: bool,
}

/// The float types the kernel runs in (f32 for the model, f64 for gradient checks).
trait Real: Copy + Send + Sync + PartialOrd + std::ops::Add<Output = Self> + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self> + std::ops::Div<Output = Self> + std::ops::AddAssign
{
    const ZERO: Self;
    const ONE: Self;
    fn of_f32(v: f32) -> Self;
    fn of_usize(v: usize) -> Self;
    fn to_i64(self) -> i64;
    fn ceil(self) -> Self;
    fn max(self, o: Self) -> Self;
}

macro_rules! impl_real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            fn of_f32(v: f32) -> Self {
                v as $t
            }
            fn of_usize(v: usize) -> Self {
                v as $t
            }
            fn to_i64(self) -> i64 {
                // Truncation toward zero, as C's (int) cast; only used on values >= 0 or for grid
                // sizes (saturating on overflow).
                self as i64
            }
            fn ceil(self) -> Self {
                <$t>::ceil(self)
            }
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
        }
    };
}
impl_real!(f32);
impl_real!(f64);

/// One bilinear sample: four offsets into a channel plane and their weights.
#[derive(Debug, Clone, Copy)]
struct Sample<T> {
    pos: [u32; 4],
    w: [T; 4],
}

/// All in-bounds samples of one ROI, bin by bin (`bin_start[b]..bin_start[b+1]`), plus the
/// averaging divisor. Out-of-bounds samples contribute exactly 0 and are left out.
struct RoiSamples<T> {
    batch: usize,
    level: usize,
    bin_start: Vec<u32>,
    samples: Vec<Sample<T>>,
    count: T,
}

/// One axis of the bilinear rule: clamp below at 0, and a coordinate in (or past) the last cell
/// snaps to it. Returns (low, high, adjusted coordinate).
#[inline]
fn axis<T: Real>(v: T, size: usize) -> (usize, usize, T) {
    let v = if v <= T::ZERO { T::ZERO } else { v };
    let low = v.to_i64() as usize;
    if low >= size - 1 {
        (size - 1, size - 1, T::of_usize(size - 1))
    } else {
        (low, low + 1, v)
    }
}

/// torchvision `bilinear_interpolate` / `pre_calc_for_bilinear_interpolate` for one point.
fn bilinear<T: Real>(height: usize, width: usize, y: T, x: T) -> Option<Sample<T>> {
    let (hf, wf) = (T::of_usize(height), T::of_usize(width));
    let neg_one = T::ZERO - T::ONE;
    if y < neg_one || y > hf || x < neg_one || x > wf {
        return None;
    }
    let (y_low, y_high, y) = axis(y, height);
    let (x_low, x_high, x) = axis(x, width);
    let ly = y - T::of_usize(y_low);
    let lx = x - T::of_usize(x_low);
    let hy = T::ONE - ly;
    let hx = T::ONE - lx;
    let pos = |yy: usize, xx: usize| (yy * width + xx) as u32;
    Some(Sample {
        pos: [pos(y_low, x_low), pos(y_low, x_high), pos(y_high, x_low), pos(y_high, x_high)],
        w: [hy * hx, hy * lx, ly * hx, ly * lx],
    })
}

impl RoiAlign {
    /// Resolves the samples of ROI `i` on its map.
    fn roi_samples<T: Real>(&self, i: usize) -> candle_core::Result<RoiSamples<T>> {
        let roi = &self.rois[i];
        let level = self.levels[i];
        let MapSpec { h: height, w: width, scale, .. } = self.maps[level];
        let p = self.output_size;
        let pf = T::of_usize(p);
        let scale = T::of_f32(scale);
        let offset = if self.aligned { T::of_f32(0.5) } else { T::ZERO };
        let start_w = T::of_f32(roi[1]) * scale - offset;
        let start_h = T::of_f32(roi[2]) * scale - offset;
        let end_w = T::of_f32(roi[3]) * scale - offset;
        let end_h = T::of_f32(roi[4]) * scale - offset;
        let mut roi_w = end_w - start_w;
        let mut roi_h = end_h - start_h;
        if !self.aligned {
            roi_w = roi_w.max(T::ONE);
            roi_h = roi_h.max(T::ONE);
        }
        let bin_h = roi_h / pf;
        let bin_w = roi_w / pf;
        let (grid_h, grid_w) = if self.sampling_ratio > 0 {
            (self.sampling_ratio as i64, self.sampling_ratio as i64)
        } else {
            ((roi_h / pf).ceil().to_i64(), (roi_w / pf).ceil().to_i64())
        };
        if grid_h.saturating_mul(grid_w) > MAX_SAMPLES_PER_BIN {
            candle_core::bail!("roi_align: roi {roi:?} needs {grid_h}x{grid_w} samples per bin (unclipped box?)");
        }
        let count = (grid_h * grid_w).max(1);
        // A negative grid (inverted box) samples nothing, as torchvision's empty loops.
        let (gh, gw) = (grid_h.max(0) as usize, grid_w.max(0) as usize);
        let (gh_f, gw_f) = (T::of_usize(gh), T::of_usize(gw));
        let half = T::of_f32(0.5);
        let mut bin_start = Vec::with_capacity(p * p + 1);
        let mut samples = Vec::with_capacity(p * p * gh * gw);
        for ph in 0..p {
            for pw in 0..p {
                bin_start.push(samples.len() as u32);
                for iy in 0..gh {
                    let y = start_h + T::of_usize(ph) * bin_h + (T::of_usize(iy) + half) * bin_h / gh_f;
                    for ix in 0..gw {
                        let x = start_w + T::of_usize(pw) * bin_w + (T::of_usize(ix) + half) * bin_w / gw_f;
                        if let Some(s) = bilinear(height, width, y, x) {
                            samples.push(s);
                        }
                    }
                }
            }
        }
        bin_start.push(samples.len() as u32);
        Ok(RoiSamples { batch: roi[0] as usize, level, bin_start, samples, count: T::of_usize(count as usize) })
    }

    fn all_samples<T: Real>(&self) -> candle_core::Result<Vec<RoiSamples<T>>> {
        (0..self.rois.len()).into_par_iter().map(|i| self.roi_samples(i)).collect()
    }

    fn input_len(&self) -> usize {
        self.maps.iter().map(|m| self.batch * self.channels * m.h * m.w).sum()
    }

    fn forward<T: Real>(&self, input: &[T]) -> candle_core::Result<Vec<T>> {
        let (n, c) = (self.batch, self.channels);
        let p2 = self.output_size * self.output_size;
        let rois = self.all_samples::<T>()?;
        let mut out = vec![T::ZERO; rois.len() * c * p2];
        if rois.is_empty() || c == 0 {
            return Ok(out);
        }
        // Channels-last copy of every map pooled from (same offsets as the input): the four
        // taps of a sample become four contiguous C-vectors, so the channel loop below is a
        // straight (vectorisable) axpy.
        let mut nhwc = vec![T::ZERO; input.len()];
        for (l, m) in self.maps.iter().enumerate() {
            if !self.levels.contains(&l) {
                continue;
            }
            let (h, w, plane) = (m.h, m.w, m.h * m.w);
            let src_map = &input[m.offset..m.offset + n * c * plane];
            nhwc[m.offset..m.offset + n * c * plane].par_chunks_mut(w * c).enumerate().for_each(|(row, dst)| {
                let (b, y) = (row / h, row % h);
                for ch in 0..c {
                    let src = &src_map[(b * c + ch) * plane + y * w..][..w];
                    for (x, &v) in src.iter().enumerate() {
                        dst[x * c + ch] = v;
                    }
                }
            });
        }
        let avx2 = has_avx2();
        out.par_chunks_mut(c * p2).zip(rois.par_iter()).for_each_init(
            || vec![T::ZERO; p2 * c],
            |acc, (dst, rs)| {
                let m = &self.maps[rs.level];
                let plane_c = m.h * m.w * c;
                let img = &nhwc[m.offset + rs.batch * plane_c..][..plane_c];
                pool_roi_dispatch(avx2, rs, img, acc, dst);
            },
        );
        Ok(out)
    }

    fn backward<T: Real>(&self, grad_out: &[T]) -> candle_core::Result<Vec<T>> {
        let c = self.channels;
        let p2 = self.output_size * self.output_size;
        let rois = self.all_samples::<T>()?;
        let mut grad_in = vec![T::ZERO; self.input_len()];
        for (l, m) in self.maps.iter().enumerate() {
            let plane = m.h * m.w;
            if plane == 0 {
                continue;
            }
            let members: Vec<usize> = (0..rois.len()).filter(|&r| rois[r].level == l).collect();
            if members.is_empty() {
                continue;
            }
            let g_map = &mut grad_in[m.offset..m.offset + self.batch * c * plane];
            // One task per (image, channel) plane; every ROI of that image scatters into it.
            g_map.par_chunks_mut(plane).enumerate().for_each(|(k, g)| {
                let (b, ch) = (k / c, k % c);
                for &r in &members {
                    let rs = &rois[r];
                    if rs.batch != b {
                        continue;
                    }
                    let go = &grad_out[(r * c + ch) * p2..][..p2];
                    for (bin, &gbin) in go.iter().enumerate() {
                        let (s0, s1) = (rs.bin_start[bin] as usize, rs.bin_start[bin + 1] as usize);
                        for s in &rs.samples[s0..s1] {
                            // torchvision: grad · w / count, added to the four taps.
                            for t in 0..4 {
                                g[s.pos[t] as usize] += gbin * s.w[t] / rs.count;
                            }
                        }
                    }
                }
            });
        }
        Ok(grad_in)
    }

    fn out_shape(&self) -> Shape {
        Shape::from((self.rois.len(), self.channels, self.output_size, self.output_size))
    }
}

/// Pools one ROI from its channels-last image `img` into `dst` (C, P, P); `acc` is (P·P, C)
/// scratch, so accumulation and division run along contiguous channel vectors.
#[inline(always)]
fn pool_roi<T: Real>(rs: &RoiSamples<T>, img: &[T], acc: &mut [T], dst: &mut [T]) {
    let p2 = rs.bin_start.len() - 1;
    let c = acc.len() / p2;
    for (bin, acc) in acc.chunks_exact_mut(c).enumerate() {
        acc.iter_mut().for_each(|a| *a = T::ZERO);
        let (s0, s1) = (rs.bin_start[bin] as usize, rs.bin_start[bin + 1] as usize);
        for s in &rs.samples[s0..s1] {
            let tap = |t: usize| &img[s.pos[t] as usize * c..][..c];
            let (f0, f1, f2, f3) = (tap(0), tap(1), tap(2), tap(3));
            let [w0, w1, w2, w3] = s.w;
            // Same expression and order as torchvision, per channel.
            for ((((a, &v0), &v1), &v2), &v3) in acc.iter_mut().zip(f0).zip(f1).zip(f2).zip(f3) {
                *a += w0 * v0 + w1 * v1 + w2 * v2 + w3 * v3;
            }
        }
        // torchvision divides the sum by count.
        acc.iter_mut().for_each(|a| *a = *a / rs.count);
    }
    for (ch, row) in dst.chunks_exact_mut(p2).enumerate() {
        for (bin, o) in row.iter_mut().enumerate() {
            *o = acc[bin * c + ch];
        }
    }
}

/// [`pool_roi`] compiled for AVX2 (8-wide; no FMA, so results are bit-identical).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pool_roi_avx2<T: Real>(rs: &RoiSamples<T>, img: &[T], acc: &mut [T], dst: &mut [T]) {
    pool_roi(rs, img, acc, dst)
}

fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn pool_roi_dispatch<T: Real>(avx2: bool, rs: &RoiSamples<T>, img: &[T], acc: &mut [T], dst: &mut [T]) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the CPU supports AVX2 (checked at run time by the caller).
        return unsafe { pool_roi_avx2(rs, img, acc, dst) };
    }
    let _ = avx2;
    pool_roi(rs, img, acc, dst)
}

impl CustomOp1 for RoiAlign {
    fn name(&self) -> &'static str {
        "roi_align"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let len = self.input_len();
        let out = match storage {
            CpuStorage::F32(d) => CpuStorage::F32(self.forward(contiguous_slice(d, layout, len, "roi_align")?)?),
            CpuStorage::F64(d) => CpuStorage::F64(self.forward(contiguous_slice(d, layout, len, "roi_align")?)?),
            _ => candle_core::bail!("roi_align: unsupported dtype {:?}", storage.dtype()),
        };
        Ok((out, self.out_shape()))
    }

    #[cfg(feature = "cuda")]
    fn cuda_fwd(&self, storage: &candle_core::CudaStorage, layout: &Layout) -> candle_core::Result<(candle_core::CudaStorage, Shape)> {
        let table = device::SampleTable::build(self)?;
        Ok((device::forward(&table, storage, layout)?, self.out_shape()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> candle_core::Result<Option<Tensor>> {
        let g = grad_res.to_device(arg.device())?.contiguous()?;
        let grad = g.apply_op1_no_bwd(&RoiAlignBackward(self.clone()))?;
        Ok(Some(grad.reshape(arg.shape())?))
    }
}

/// The gradient of [`RoiAlign`] w.r.t. its (flat) input, as an op on the output gradient.
struct RoiAlignBackward(RoiAlign);

impl CustomOp1 for RoiAlignBackward {
    fn name(&self) -> &'static str {
        "roi_align_backward"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let op = &self.0;
        let expected = op.out_shape();
        if layout.shape() != &expected {
            candle_core::bail!("roi_align backward: gradient shape {:?}, expected {:?}", layout.shape(), expected);
        }
        let len = expected.elem_count();
        let out = match storage {
            CpuStorage::F32(g) => CpuStorage::F32(op.backward(contiguous_slice(g, layout, len, "roi_align backward")?)?),
            CpuStorage::F64(g) => CpuStorage::F64(op.backward(contiguous_slice(g, layout, len, "roi_align backward")?)?),
            _ => candle_core::bail!("roi_align backward: unsupported dtype {:?}", storage.dtype()),
        };
        Ok((out, Shape::from(op.input_len())))
    }

    #[cfg(feature = "cuda")]
    fn cuda_fwd(&self, storage: &candle_core::CudaStorage, layout: &Layout) -> candle_core::Result<(candle_core::CudaStorage, Shape)> {
        let op = &self.0;
        if layout.shape() != &op.out_shape() {
            candle_core::bail!("roi_align backward: gradient shape {:?}, expected {:?}", layout.shape(), op.out_shape());
        }
        let table = device::SampleTable::build(op)?;
        Ok((device::backward(&table, op.input_len(), storage, layout)?, Shape::from(op.input_len())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constant map pools to the constant wherever the samples stay inside it.
    #[test]
    fn constant_map_pools_to_constant() -> candle_core::Result<()> {
        let x = Tensor::full(3.0f32, (1, 2, 10, 10), &Device::Cpu)?;
        let y = roi_align(&x, &[[0.0, 8.0, 8.0, 24.0, 30.0]], 2, 0.25, 0, true)?;
        for v in y.flatten_all()?.to_vec1::<f32>()? {
            assert!((v - 3.0).abs() < 1e-6, "{v}");
        }
        Ok(())
    }

    /// A ramp f(y, x) = x is reproduced exactly at the bin centres (bilinear is exact on ramps).
    #[test]
    fn ramp_is_sampled_at_bin_centres() -> candle_core::Result<()> {
        let (h, w) = (6usize, 8usize);
        let v: Vec<f32> = (0..h * w).map(|i| (i % w) as f32).collect();
        let x = Tensor::from_vec(v, (1, 1, h, w), &Device::Cpu)?;
        // Box x in [1, 5] (aligned: [0.5, 4.5] in sample coords), 2 bins → centres 1.5 and 3.5.
        let y = roi_align(&x, &[[0.0, 1.0, 1.0, 5.0, 3.0]], 2, 1.0, 0, true)?;
        let got = y.flatten_all()?.to_vec1::<f32>()?;
        assert_eq!(got, vec![1.5, 3.5, 1.5, 3.5]);
        Ok(())
    }

    #[test]
    fn bad_batch_index_is_an_error() {
        let x = Tensor::zeros((1, 1, 4, 4), DType::F32, &Device::Cpu).unwrap();
        assert!(roi_align(&x, &[[1.0, 0.0, 0.0, 2.0, 2.0]], 2, 1.0, 0, true).is_err());
        assert!(roi_align(&x, &[[0.0, f32::NAN, 0.0, 2.0, 2.0]], 2, 1.0, 0, true).is_err());
    }

    /// The spec §6 formula evaluated literally, one output value at a time.
    fn naive(x: &[f64], (h, w): (usize, usize), roi: [f64; 4], p: usize, scale: f64) -> Vec<f64> {
        let at = |y: f64, xx: f64| -> f64 {
            if y < -1.0 || y > h as f64 || xx < -1.0 || xx > w as f64 {
                return 0.0;
            }
            let (mut y, mut xx) = (y.max(0.0), xx.max(0.0));
            let (mut y0, mut x0) = (y.floor() as usize, xx.floor() as usize);
            let y1 = if y0 >= h - 1 { y0 = h - 1; y = y0 as f64; y0 } else { y0 + 1 };
            let x1 = if x0 >= w - 1 { x0 = w - 1; xx = x0 as f64; x0 } else { x0 + 1 };
            let (ly, lx) = (y - y0 as f64, xx - x0 as f64);
            let f = |a: usize, b: usize| x[a * w + b];
            (1.0 - ly) * (1.0 - lx) * f(y0, x0) + (1.0 - ly) * lx * f(y0, x1) + ly * (1.0 - lx) * f(y1, x0) + ly * lx * f(y1, x1)
        };
        let [x1, y1, x2, y2] = roi.map(|v| v * scale - 0.5);
        let (rw, rh) = (x2 - x1, y2 - y1);
        let (bw, bh) = (rw / p as f64, rh / p as f64);
        let (gh, gw) = ((rh / p as f64).ceil().max(0.0) as usize, (rw / p as f64).ceil().max(0.0) as usize);
        let count = ((gh * gw) as f64).max(1.0);
        let mut out = Vec::new();
        for ph in 0..p {
            for pw in 0..p {
                let mut acc = 0.0;
                for iy in 0..gh {
                    for ix in 0..gw {
                        let y = y1 + ph as f64 * bh + (iy as f64 + 0.5) * bh / gh as f64;
                        let xx = x1 + pw as f64 * bw + (ix as f64 + 0.5) * bw / gw as f64;
                        acc += at(y, xx);
                    }
                }
                out.push(acc / count);
            }
        }
        out
    }

    /// Edge-case ROIs (partly / fully outside, sub-pixel, inverted, last row/column) against the
    /// literal formula.
    #[test]
    fn matches_literal_formula_on_edge_cases() -> candle_core::Result<()> {
        let (h, w) = (5usize, 7usize);
        let x: Vec<f64> = (0..h * w).map(|i| ((i * 37 % 11) as f64) - 4.5).collect();
        let t = Tensor::from_vec(x.clone(), (1, 1, h, w), &Device::Cpu)?;
        let rois = [[-3.0, -2.0, 4.0, 5.0], [10.0, 6.0, 16.0, 11.0], [5.2, 3.1, 5.6, 3.3], [20.0, 20.0, 30.0, 30.0], [6.0, 6.0, 2.0, 1.0], [0.0, 0.0, 14.0, 10.0]];
        for r in rois {
            let ours = roi_align(&t, &[[0.0, r[0] as f32, r[1] as f32, r[2] as f32, r[3] as f32]], 3, 0.5, 0, true)?;
            let ours = ours.flatten_all()?.to_vec1::<f64>()?;
            let want = naive(&x, (h, w), r.map(|v| v as f32 as f64), 3, 0.5);
            for (a, b) in ours.iter().zip(&want) {
                assert!((a - b).abs() < 1e-12, "roi {r:?}: {ours:?} vs {want:?}");
            }
        }
        let empty = roi_align(&t, &[], 3, 0.5, 0, true)?;
        assert_eq!(empty.dims(), [0, 1, 3, 3]);
        Ok(())
    }
}
