//! `Box2BoxTransform`: the (dx, dy, dw, dh) box parametrisation of R-CNN (spec §5.3).
//!
//! Works on plain `[f32; 4]` XYXY boxes in f32, operation for operation as detectron2, so decoded
//! boxes match the reference to float rounding. Targets for training (`get_deltas`) are
//! constants, so nothing here needs autograd.

/// detectron2's default clamp on dw/dh: log(1000 / 16).
pub const DEFAULT_SCALE_CLAMP: f32 = 4.135_166_6;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Box2BoxTransform {
    pub weights: [f32; 4],
    pub scale_clamp: f32,
}

impl Box2BoxTransform {
    pub fn new(weights: [f32; 4]) -> Self {
        Box2BoxTransform { weights, scale_clamp: (1000.0f64 / 16.0).ln() as f32 }
    }

    /// Applies `delta` to `src`, returning the predicted XYXY box.
    pub fn apply(&self, delta: [f32; 4], src: [f32; 4]) -> [f32; 4] {
        let [wx, wy, ww, wh] = self.weights;
        let width = src[2] - src[0];
        let height = src[3] - src[1];
        let ctr_x = src[0] + 0.5 * width;
        let ctr_y = src[1] + 0.5 * height;
        let dx = delta[0] / wx;
        let dy = delta[1] / wy;
        let dw = (delta[2] / ww).min(self.scale_clamp);
        let dh = (delta[3] / wh).min(self.scale_clamp);
        let pcx = dx * width + ctr_x;
        let pcy = dy * height + ctr_y;
        let pw = dw.exp() * width;
        let ph = dh.exp() * height;
        [pcx - 0.5 * pw, pcy - 0.5 * ph, pcx + 0.5 * pw, pcy + 0.5 * ph]
    }

    /// Decodes one delta per box.
    pub fn apply_deltas(&self, deltas: &[[f32; 4]], boxes: &[[f32; 4]]) -> Vec<[f32; 4]> {
        assert_eq!(deltas.len(), boxes.len(), "apply_deltas: one delta per box");
        deltas.iter().zip(boxes).map(|(d, b)| self.apply(*d, *b)).collect()
    }

    /// The deltas that turn `src` into `target` (training regression targets).
    pub fn get_deltas(&self, src: [f32; 4], target: [f32; 4]) -> [f32; 4] {
        let [wx, wy, ww, wh] = self.weights;
        let sw = src[2] - src[0];
        let sh = src[3] - src[1];
        let sx = src[0] + 0.5 * sw;
        let sy = src[1] + 0.5 * sh;
        let tw = target[2] - target[0];
        let th = target[3] - target[1];
        let tx = target[0] + 0.5 * tw;
        let ty = target[1] + 0.5 * th;
        [wx * (tx - sx) / sw, wy * (ty - sy) / sh, ww * (tw / sw).ln(), wh * (th / sh).ln()]
    }
}

/// Clips a box to an image of `(height, width)` (detectron2 `Boxes.clip`).
pub fn clip_box(b: [f32; 4], height: usize, width: usize) -> [f32; 4] {
    let (h, w) = (height as f32, width as f32);
    [b[0].clamp(0.0, w), b[1].clamp(0.0, h), b[2].clamp(0.0, w), b[3].clamp(0.0, h)]
}

/// detectron2 `Boxes.nonempty(threshold)`: width and height strictly greater than `threshold`.
pub fn is_nonempty(b: [f32; 4], threshold: f32) -> bool {
    (b[2] - b[0]) > threshold && (b[3] - b[1]) > threshold
}

/// Reads an (N, 4) f32 tensor into boxes.
pub fn boxes_from_tensor(t: &candle_core::Tensor) -> candle_core::Result<Vec<[f32; 4]>> {
    let v = t.to_dtype(candle_core::DType::F32)?.to_vec2::<f32>()?;
    Ok(v.into_iter().map(|r| [r[0], r[1], r[2], r[3]]).collect())
}

/// Boxes as an (N, 4) f32 tensor.
pub fn boxes_to_tensor(b: &[[f32; 4]], device: &candle_core::Device) -> candle_core::Result<candle_core::Tensor> {
    let flat: Vec<f32> = b.iter().flatten().copied().collect();
    candle_core::Tensor::from_vec(flat, (b.len(), 4), device)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deltas_round_trip() {
        let t = Box2BoxTransform::new([10.0, 10.0, 5.0, 5.0]);
        let src = [10.0, 20.0, 50.0, 80.0];
        let dst = [12.0, 18.0, 61.0, 70.0];
        let d = t.get_deltas(src, dst);
        let back = t.apply(d, src);
        for k in 0..4 {
            assert!((back[k] - dst[k]).abs() < 1e-3, "{back:?} vs {dst:?}");
        }
    }

    #[test]
    fn scale_is_clamped() {
        let t = Box2BoxTransform::new([1.0; 4]);
        let b = t.apply([0.0, 0.0, 100.0, 100.0], [0.0, 0.0, 16.0, 16.0]);
        assert!((b[2] - b[0] - 1000.0).abs() < 0.1);
        assert_eq!(t.scale_clamp, DEFAULT_SCALE_CLAMP);
    }
}
