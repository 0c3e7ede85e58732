//! Flattening of the RPN head's raw outputs into the anchor order (y, x, a) of
//! `DefaultAnchorGenerator::grid_anchors` (spec §5.2).

use candle_core::{Result, Tensor};

/// `(N, A, H, W)` → `(N, H·W·A)`: `permute(0, 2, 3, 1).flatten(1)`.
pub fn flatten_objectness_logits(t: &Tensor) -> Result<Tensor> {
    t.permute((0, 2, 3, 1))?.flatten_from(1)
}

/// `(N, A·B, H, W)` → `(N, H·W·A, B)`: `view(N, A, B, H, W).permute(0, 3, 4, 1, 2).flatten(1, -2)`,
/// i.e. channel a·B + d holds delta d of anchor a.
pub fn flatten_anchor_deltas(t: &Tensor, box_dim: usize) -> Result<Tensor> {
    let (n, c, h, w) = t.dims4()?;
    if box_dim == 0 || c % box_dim != 0 {
        candle_core::bail!("anchor deltas: {c} channels is not a multiple of the box dimension {box_dim}");
    }
    t.reshape((n, c / box_dim, box_dim, h, w))?.permute((0, 3, 4, 1, 2))?.reshape((n, (), box_dim))
}

/// Image `image` of a flattened `(N, H·W·A)` logits tensor, as a host vector.
pub fn logits_of_image(flat: &Tensor, image: usize) -> Result<Vec<f32>> {
    flat.get(image)?.to_dtype(candle_core::DType::F32)?.to_vec1()
}

/// Image `image` of a flattened `(N, H·W·A, 4)` deltas tensor, as host boxes.
pub fn deltas_of_image(flat: &Tensor, image: usize) -> Result<Vec<[f32; 4]>> {
    let d = flat.get(image)?;
    let (_, b) = d.dims2()?;
    if b != 4 {
        candle_core::bail!("anchor deltas: box dimension {b}, expected 4");
    }
    let v: Vec<f32> = d.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1()?;
    Ok(v.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn flattening_follows_anchor_order() -> Result<()> {
        // N=1, A=2, H=2, W=3; value encodes (a, h, w).
        let (a, h, w) = (2, 2, 3);
        let v: Vec<f32> = (0..a * h * w).map(|i| i as f32).collect();
        let t = Tensor::from_vec(v, (1, a, h, w), &Device::Cpu)?;
        let flat = logits_of_image(&flatten_objectness_logits(&t)?, 0)?;
        // index (y, x, a) → source a·H·W + y·W + x
        for y in 0..h {
            for x in 0..w {
                for k in 0..a {
                    assert_eq!(flat[(y * w + x) * a + k], (k * h * w + y * w + x) as f32);
                }
            }
        }
        let dv: Vec<f32> = (0..a * 4 * h * w).map(|i| i as f32).collect();
        let dt = Tensor::from_vec(dv, (1, a * 4, h, w), &Device::Cpu)?;
        let d = deltas_of_image(&flatten_anchor_deltas(&dt, 4)?, 0)?;
        assert_eq!(d.len(), h * w * a);
        let (y, x, k, c) = (1, 2, 1, 3);
        assert_eq!(d[(y * w + x) * a + k][c], (((k * 4 + c) * h + y) * w + x) as f32);
        Ok(())
    }
}
