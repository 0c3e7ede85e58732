//! Is this depth map millimetres the model can use? Statistics of the valid (finite, > 0)
//! values and the verdict `read_depth_with` applies after scaling.
//!
//! The model sees depth clipped to [`DEPTH_MIN_MM`, `DEPTH_MAX_MM`] = [250, 1500] mm (spec §2):
//! whatever lies outside is one flat grey. A depth map is refused when
//! * fewer than [`MIN_IN_RANGE_FRACTION`] of its valid pixels lie in that range (0.1 mm units:
//!   values ×10, nearly all beyond 1500; disparities in pixels, 10–200, all below 250), or
//! * it is flat: [`MAX_MODE_FRACTION`] or more of the valid pixels share one value (every pixel
//!   65535, a sensor's "no measurement" or saturation code), or the 1st–99th percentile spread is
//!   below [`MIN_DYNAMIC_RANGE_MM`].
//!
//! Real sensor frames (OSD, OCID, the fixtures) pass with a wide margin: most of their valid
//! pixels lie in range and their values spread over hundreds of millimetres.

use super::depth::{DEPTH_MAX_MM, DEPTH_MIN_MM};
use std::fmt;

/// Below this fraction of valid pixels inside [250, 1500] mm the input is refused.
pub const MIN_IN_RANGE_FRACTION: f64 = 0.10;
/// At or above this fraction of valid pixels at a single value the depth is flat.
pub const MAX_MODE_FRACTION: f64 = 0.90;
/// A 1st–99th percentile spread below this (mm) is flat depth.
pub const MIN_DYNAMIC_RANGE_MM: f32 = 10.0;

/// Statistics of a depth map's valid values (finite and > 0), in the map's unit (mm once
/// scaled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthStats {
    pub height: usize,
    pub width: usize,
    /// Pixels that hold a measurement (finite and > 0).
    pub valid: usize,
    /// Valid pixels inside [250, 1500] mm, below 250, above 1500.
    pub in_range: usize,
    pub below: usize,
    pub above: usize,
    pub min: f32,
    pub max: f32,
    /// 1st percentile, median and 99th percentile of the valid values.
    pub p1: f32,
    pub median: f32,
    pub p99: f32,
    /// The most frequent valid value and how many pixels hold it.
    pub mode: f32,
    pub mode_count: usize,
}

impl DepthStats {
    /// The statistics of `values` (an H×W map); `None` when no value is valid.
    pub fn of(values: &[f32], height: usize, width: usize) -> Option<DepthStats> {
        let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite() && *x > 0.0).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_unstable_by(f32::total_cmp);
        let n = v.len();
        let at = |q: f64| v[((n - 1) as f64 * q).round() as usize];
        let (lo, hi) = (DEPTH_MIN_MM as f32, DEPTH_MAX_MM as f32);
        let below = v.partition_point(|&x| x < lo);
        let above = n - v.partition_point(|&x| x <= hi);
        let (mut mode, mut mode_count, mut run) = (v[0], 0, 0);
        for i in 0..n {
            run = if i > 0 && v[i] == v[i - 1] { run + 1 } else { 1 };
            if run > mode_count {
                (mode, mode_count) = (v[i], run);
            }
        }
        Some(DepthStats {
            height,
            width,
            valid: n,
            in_range: n - below - above,
            below,
            above,
            min: v[0],
            max: v[n - 1],
            p1: at(0.01),
            median: at(0.5),
            p99: at(0.99),
            mode,
            mode_count,
        })
    }

    pub fn valid_fraction(&self) -> f64 {
        self.valid as f64 / (self.height * self.width).max(1) as f64
    }
    pub fn in_range_fraction(&self) -> f64 {
        self.in_range as f64 / self.valid as f64
    }
    pub fn mode_fraction(&self) -> f64 {
        self.mode_count as f64 / self.valid as f64
    }
    /// Spread of the valid values between the 1st and the 99th percentile.
    pub fn dynamic_range(&self) -> f32 {
        self.p99 - self.p1
    }

    /// Why these values cannot be millimetre depth of a scene the model can see, if they cannot.
    pub fn problem(&self) -> Option<DepthProblem> {
        if self.mode_fraction() >= MAX_MODE_FRACTION {
            return Some(DepthProblem::SingleValue);
        }
        if self.dynamic_range() < MIN_DYNAMIC_RANGE_MM {
            return Some(DepthProblem::NoDynamicRange);
        }
        if self.in_range_fraction() < MIN_IN_RANGE_FRACTION {
            return Some(if self.above > self.below { DepthProblem::BeyondRange } else { DepthProblem::BelowRange });
        }
        None
    }
}

impl fmt::Display for DepthStats {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let pct = |k: usize| 100.0 * k as f64 / self.valid as f64;
        write!(
            f,
            "{}x{}, {:.1}% valid (non-zero); of the valid pixels {:.1}% within [{DEPTH_MIN_MM}, {DEPTH_MAX_MM}] mm, \
             {:.1}% below, {:.1}% above; values {}..{}, 1st-99th percentile {}..{} (dynamic range {}), median {}; \
             the most frequent value {} holds {:.1}%",
            self.width,
            self.height,
            100.0 * self.valid_fraction(),
            pct(self.in_range),
            pct(self.below),
            pct(self.above),
            num(self.min),
            num(self.max),
            num(self.p1),
            num(self.p99),
            num(self.dynamic_range()),
            num(self.median),
            num(self.mode),
            pct(self.mode_count),
        )
    }
}

/// A value for messages: integers as such, others with at most 1 decimal (4 below 10).
fn num(x: f32) -> String {
    let k = if x.abs() >= 10.0 { 1e1 } else { 1e4 };
    let r = (x as f64 * k).round() / k;
    format!("{r}")
}

/// What makes a depth map unusable as millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthProblem {
    /// Nearly every valid pixel holds the same value.
    SingleValue,
    /// The values barely vary.
    NoDynamicRange,
    /// Nearly all values lie beyond 1500 mm (e.g. 0.1 mm units).
    BeyondRange,
    /// Nearly all values lie below 250 mm (e.g. disparity in pixels, centimetres).
    BelowRange,
}

/// Factors `--depth-scale` could take, with the unit they stand for.
const UNIT_FACTORS: [(f32, &str); 5] =
    [(0.1, "0.1 mm units"), (0.125, "1/8 mm units"), (0.01, "0.01 mm units"), (10.0, "centimetres"), (1000.0, "metres")];

impl DepthProblem {
    /// The sentence that says what is wrong, for `stats` in millimetres after `scale`.
    pub fn describe(&self, s: &DepthStats, scale: f32) -> String {
        match self {
            DepthProblem::SingleValue => {
                let code = if (s.mode / scale - 65535.0).abs() < 0.5 {
                    " (65535 is the largest 16-bit value: a sensor's \"no measurement\" or saturation code)"
                } else {
                    ""
                };
                format!("the depth is flat: {:.1}% of the valid pixels hold the single value {}{code}", 100.0 * s.mode_fraction(), num(s.mode))
            }
            DepthProblem::NoDynamicRange => {
                format!("the depth is flat: 98% of the valid values lie within {} mm (need at least {MIN_DYNAMIC_RANGE_MM} mm of spread)", num(s.dynamic_range()))
            }
            DepthProblem::BeyondRange | DepthProblem::BelowRange => format!(
                "only {:.1}% of the valid pixels lie within the model's range [{DEPTH_MIN_MM}, {DEPTH_MAX_MM}] mm (median {})",
                100.0 * s.in_range_fraction(),
                num(s.median)
            ),
        }
    }

    /// What to do about it: the `--depth-scale` factor that would put most values in range,
    /// when one does.
    pub fn fix(&self, s: &DepthStats, scale: f32) -> String {
        let mut fix = String::new();
        if matches!(self, DepthProblem::BeyondRange | DepthProblem::BelowRange) {
            let in_range = |f: f32| {
                let (lo, hi) = (DEPTH_MIN_MM as f32 / f, DEPTH_MAX_MM as f32 / f);
                // The median and both percentiles inside the range is a good sign for a unit.
                [s.p1, s.median, s.p99].iter().filter(|&&x| (lo..=hi).contains(&x)).count()
            };
            let best = UNIT_FACTORS.iter().map(|&(f, unit)| (in_range(f), f, unit)).filter(|&(k, _, _)| k >= 2).max_by_key(|&(k, _, _)| k);
            if let Some((_, f, unit)) = best {
                fix = format!("if the values are {unit}, give --depth-scale {} (mm = raw x factor); ", num(f * scale));
            }
            if *self == DepthProblem::BelowRange {
                fix.push_str("a disparity map (pixels) is not depth: convert it first (depth = focal length x baseline / disparity); ");
            }
        }
        fix.push_str(&format!(
            "the model expects depth in millimetres, mostly within [{DEPTH_MIN_MM}, {DEPTH_MAX_MM}] mm (--depth-scale converts other units; --accept-depth runs anyway)"
        ));
        fix
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(n: usize, lo: f32, hi: f32) -> Vec<f32> {
        (0..n).map(|i| lo + (hi - lo) * i as f32 / (n - 1) as f32).collect()
    }

    #[test]
    fn statistics_of_a_ramp() {
        let mut v = ramp(1000, 100.0, 2100.0);
        v.extend([0.0; 1000]);
        let s = DepthStats::of(&v, 40, 50).unwrap();
        assert_eq!((s.valid, s.min, s.max), (1000, 100.0, 2100.0));
        assert!((s.valid_fraction() - 0.5).abs() < 1e-9);
        assert!((s.in_range_fraction() - 0.625).abs() < 0.01, "{s}");
        assert!((s.median - 1100.0).abs() < 3.0 && (s.p1 - 120.0).abs() < 3.0 && (s.p99 - 2080.0).abs() < 3.0, "{s}");
        assert_eq!(s.problem(), None);
        assert!(DepthStats::of(&[0.0, -1.0, f32::NAN], 1, 3).is_none());
    }

    #[test]
    fn verdicts() {
        let s = |v: &[f32]| DepthStats::of(v, 1, v.len()).unwrap();
        assert_eq!(s(&[65535.0; 100]).problem(), Some(DepthProblem::SingleValue));
        let mut noisy: Vec<f32> = ramp(100, 800.0, 805.0);
        assert_eq!(s(&noisy).problem(), Some(DepthProblem::NoDynamicRange));
        noisy.extend(ramp(100, 600.0, 1200.0));
        assert_eq!(s(&noisy).problem(), None);
        let tenth_mm = ramp(1000, 5000.0, 14000.0);
        assert_eq!(s(&tenth_mm).problem(), Some(DepthProblem::BeyondRange));
        let fix = DepthProblem::BeyondRange.fix(&s(&tenth_mm), 1.0);
        assert!(fix.contains("--depth-scale 0.1 "), "{fix}");
        let disparity = ramp(1000, 10.0, 200.0);
        assert_eq!(s(&disparity).problem(), Some(DepthProblem::BelowRange));
        let fix = DepthProblem::BelowRange.fix(&s(&disparity), 1.0);
        assert!(fix.contains("disparity") && !fix.contains("--depth-scale 10 "), "{fix}");
        let cm = ramp(1000, 60.0, 140.0);
        let fix = DepthProblem::BelowRange.fix(&s(&cm), 1.0);
        assert!(fix.contains("centimetres") && fix.contains("--depth-scale 10 "), "{fix}");
    }
}
