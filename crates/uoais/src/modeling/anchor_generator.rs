//! detectron2 `DefaultAnchorGenerator` (spec §5.1): per level, a set of cell anchors centred
//! at the origin, shifted to every feature-map location.

use crate::config::AnchorConfig;

#[derive(Debug, Clone)]
pub struct DefaultAnchorGenerator {
    strides: Vec<usize>,
    offset: f32,
    /// Per level, the cell anchors (−w/2, −h/2, w/2, h/2) in the order size-major, then ratio.
    cell_anchors: Vec<Vec<[f32; 4]>>,
}

/// `sizes` / `aspect_ratios` hold either one list per level or a single list used by every
/// level (detectron2 `_broadcast_params`).
fn broadcast<'a>(what: &str, params: &'a [Vec<f32>], levels: usize) -> candle_core::Result<Vec<&'a [f32]>> {
    match params.len() {
        1 => Ok(vec![params[0].as_slice(); levels]),
        n if n == levels => Ok(params.iter().map(|p| p.as_slice()).collect()),
        n => {
            candle_core::bail!("anchor generator: {n} lists of {what} for {levels} feature levels (need 1 or {levels})")
        }
    }
}

/// detectron2 `generate_cell_anchors`: Python floats (f64), stored as f32.
fn cell_anchors(sizes: &[f32], aspect_ratios: &[f32]) -> Vec<[f32; 4]> {
    let mut out = Vec::with_capacity(sizes.len() * aspect_ratios.len());
    for &size in sizes {
        let area = (size as f64) * (size as f64);
        for &ratio in aspect_ratios {
            let w = (area / ratio as f64).sqrt();
            let h = ratio as f64 * w;
            out.push([(-w / 2.0) as f32, (-h / 2.0) as f32, (w / 2.0) as f32, (h / 2.0) as f32]);
        }
    }
    out
}

impl DefaultAnchorGenerator {
    /// `strides`: the feature stride of each level in input pixels (p2..p6: 4, 8, 16, 32, 64).
    pub fn new(cfg: &AnchorConfig, strides: &[usize]) -> candle_core::Result<Self> {
        let levels = strides.len();
        let sizes = broadcast("sizes", &cfg.sizes, levels)?;
        let ratios = broadcast("aspect ratios", &cfg.aspect_ratios, levels)?;
        let cell_anchors: Vec<Vec<[f32; 4]>> = sizes.iter().zip(&ratios).map(|(s, r)| cell_anchors(s, r)).collect();
        if cell_anchors.iter().any(|c| c.is_empty()) {
            candle_core::bail!("anchor generator: a level has no anchor sizes or no aspect ratios");
        }
        if !(0.0..1.0).contains(&cfg.offset) {
            candle_core::bail!("anchor generator: offset {} must be in [0, 1)", cfg.offset);
        }
        Ok(DefaultAnchorGenerator { strides: strides.to_vec(), offset: cfg.offset, cell_anchors })
    }

    pub fn num_levels(&self) -> usize {
        self.strides.len()
    }

    pub fn strides(&self) -> &[usize] {
        &self.strides
    }

    /// Anchors per location of each level (A = 3 for the UOAIS configs).
    pub fn num_anchors_per_level(&self) -> Vec<usize> {
        self.cell_anchors.iter().map(|c| c.len()).collect()
    }

    /// Anchors of every level for feature maps of `(H, W)` per level, flattened in the order
    /// (y, x, a) — the order the RPN head outputs are flattened to. Levels beyond the shorter of
    /// `level_sizes` and the configured strides are not produced; callers check the counts.
    pub fn grid_anchors(&self, level_sizes: &[(usize, usize)]) -> Vec<Vec<[f32; 4]>> {
        level_sizes
            .iter()
            .zip(self.strides.iter().zip(&self.cell_anchors))
            .map(|(&(h, w), (&stride, cells))| {
                // torch.arange(offset*stride, size*stride, step=stride, dtype=float32): start + i*step
                // evaluated in double, then rounded once to f32.
                let shift = |i: usize| (self.offset as f64 * stride as f64 + (i * stride) as f64) as f32;
                let mut out = Vec::with_capacity(h * w * cells.len());
                for y in 0..h {
                    let sy = shift(y);
                    for x in 0..w {
                        let sx = shift(x);
                        out.extend(cells.iter().map(|c| [sx + c[0], sy + c[1], sx + c[2], sy + c[3]]));
                    }
                }
                out
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> AnchorConfig {
        AnchorConfig { sizes: vec![vec![16.0], vec![32.0]], aspect_ratios: vec![vec![0.5, 1.0, 2.0]], offset: 0.0 }
    }

    #[test]
    fn cell_anchor_shapes() {
        let g = DefaultAnchorGenerator::new(&cfg(), &[4, 8]).unwrap();
        let a = g.grid_anchors(&[(1, 2), (1, 1)]);
        assert_eq!(a[0].len(), 6);
        assert_eq!(a[1].len(), 3);
        // ratio 1.0 is the square of side 16; ratio 2.0 is twice as high as wide.
        assert_eq!(a[0][1], [-8.0, -8.0, 8.0, 8.0]);
        let r2 = a[0][2];
        assert!(((r2[3] - r2[1]) / (r2[2] - r2[0]) - 2.0).abs() < 1e-6);
        // second location of level 0 is shifted by the stride in x only.
        assert_eq!(a[0][4], [-4.0, -8.0, 12.0, 8.0]);
    }

    #[test]
    fn rejects_mismatched_levels() {
        assert!(DefaultAnchorGenerator::new(&cfg(), &[4, 8, 16]).is_err());
    }
}
