//! The whole-pipeline benchmark: `Predictor::predict_traced` on one RGB-D frame, repeated, with
//! the wall and process-CPU time of each stage the predictor reports.

use anyhow::{Context, Result};
use std::time::Duration;

use uoais::predictor::Predictor;
use uoais::preprocess::image::{DepthImage, RgbImage};
use uoais::synth::generate::{generate, SceneChoice, SynthConfig};
use uoais::util::timing::StageTimer;
use uoais::util::trace::Trace;

/// The stages `Predictor::predict_traced` times, in pipeline order.
pub const PIPELINE_STAGES: &[&str] = &["preprocess", "backbone+FPN", "RPN", "box head", "mask heads", "post-process"];

/// A plausible RGB-D frame without any file: a synthetic table or bin scene with 8–20 objects
/// (the `synth` renderer, sensor noise included), depth in millimetres.
pub fn synthetic_frame(width: usize, height: usize, seed: u64) -> Result<(RgbImage, DepthImage)> {
    let cfg =
        SynthConfig { width, height, scene: SceneChoice::Mixed, min_objects: 8, max_objects: 20, ..Default::default() };
    let s = generate(&cfg, seed);
    let rgb = RgbImage::new(height, width, s.colour).context("synthetic colour image")?;
    let mm = s.depth.iter().map(|m| m * 1000.0).collect();
    let depth = DepthImage::new(height, width, mm).context("synthetic depth image")?;
    Ok((rgb, depth))
}

/// Wall and CPU time of one stage in one iteration.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageSample {
    pub wall: Duration,
    pub cpu: Duration,
}

/// All timed iterations of the pipeline.
#[derive(Debug, Clone)]
pub struct PipelineTimings {
    /// `samples[i][s]`: iteration i, stage `PIPELINE_STAGES[s]`.
    pub samples: Vec<Vec<StageSample>>,
    pub warmup: Duration,
    pub num_proposals: usize,
    pub num_detections: usize,
}

/// Runs the pipeline once to warm up, then `iters` timed times.
pub fn time_pipeline(
    predictor: &Predictor,
    rgb: Option<&RgbImage>,
    depth: Option<&DepthImage>,
    iters: usize,
) -> Result<PipelineTimings> {
    let run = || -> Result<(StageTimer, usize, usize)> {
        let mut timer = device_timer(predictor.device());
        let p = predictor.predict_traced(rgb, depth, &mut Trace::off(), &mut timer)?;
        Ok((timer, p.num_proposals, p.instances.len()))
    };
    let (warm, _, _) = run()?;
    let mut samples = Vec::with_capacity(iters);
    let (mut num_proposals, mut num_detections) = (0, 0);
    for _ in 0..iters {
        let (timer, p, d) = run()?;
        (num_proposals, num_detections) = (p, d);
        let row = PIPELINE_STAGES
            .iter()
            .map(|s| {
                let wall = timer.entries().iter().find(|(n, _)| n == s).map(|(_, d)| *d).unwrap_or_default();
                StageSample { wall, cpu: timer.cpu(s).unwrap_or_default() }
            })
            .collect();
        samples.push(row);
    }
    Ok(PipelineTimings { samples, warmup: warm.total(), num_proposals, num_detections })
}

/// A stage timer that waits for `device` at every stage boundary (a no-op on the CPU).
pub fn device_timer(device: &candle_core::Device) -> StageTimer {
    if device.is_cpu() {
        return StageTimer::new();
    }
    let dev = device.clone();
    StageTimer::new().with_sync(Box::new(move || {
        // A failed synchronize shows again at the next op, with its error.
        let _ = dev.synchronize();
    }))
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// One table over several runs (e.g. 100 and 20 forced detections): per stage the min wall time
/// of each run, as the issue tables compare them.
pub fn comparison_table(runs: &[(String, PipelineTimings)]) -> String {
    let mut s = format!("{:<14}", "stage [s, min]");
    for (label, _) in runs {
        s += &format!(" {label:>12}");
    }
    s.push('\n');
    let min = |v: &mut dyn Iterator<Item = StageSample>| v.map(|x| secs(x.wall)).fold(f64::INFINITY, f64::min);
    for (i, name) in PIPELINE_STAGES.iter().enumerate() {
        s += &format!("{name:<14}");
        for (_, t) in runs {
            s += &format!(" {:>12.3}", min(&mut t.column(i)));
        }
        s.push('\n');
    }
    s += &format!("{:<14}", "total");
    for (_, t) in runs {
        s += &format!(" {:>12.3}", min(&mut t.totals()));
    }
    s.push('\n');
    s
}

impl PipelineTimings {
    fn column(&self, s: usize) -> impl Iterator<Item = StageSample> + '_ {
        self.samples.iter().map(move |row| row[s])
    }

    fn totals(&self) -> impl Iterator<Item = StageSample> + '_ {
        self.samples
            .iter()
            .map(|row| StageSample { wall: row.iter().map(|x| x.wall).sum(), cpu: row.iter().map(|x| x.cpu).sum() })
    }

    /// Table: stage, mean / min wall, mean CPU seconds, CPU/wall (≈ busy threads).
    pub fn table(&self) -> String {
        let n = self.samples.len().max(1) as f64;
        let line = |name: &str, it: &mut dyn Iterator<Item = StageSample>| {
            let v: Vec<StageSample> = it.collect();
            let mean = v.iter().map(|x| secs(x.wall)).sum::<f64>() / n;
            let min = v.iter().map(|x| secs(x.wall)).fold(f64::INFINITY, f64::min);
            let cpu = v.iter().map(|x| secs(x.cpu)).sum::<f64>() / n;
            let par = if mean > 0.0 { cpu / mean } else { 0.0 };
            format!("{name:<14} {mean:>10.3} {min:>10.3} {cpu:>10.3} {par:>9.2}\n")
        };
        let mut s =
            format!("{:<14} {:>10} {:>10} {:>10} {:>9}\n", "stage", "mean [s]", "min [s]", "cpu [s]", "cpu/wall");
        for (i, name) in PIPELINE_STAGES.iter().enumerate() {
            s += &line(name, &mut self.column(i));
        }
        s += &line("total", &mut self.totals());
        s
    }
}

/// The 1-, 5- and 15-minute load averages (Linux `/proc/loadavg`).
pub fn load_average() -> Option<String> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    Some(s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::random_weights::RandomWeights;
    use uoais::config::presets;
    use uoais::modeling::uoais_net::UoaisNet;
    use candle_core::{DType, Device};

    #[test]
    fn synthetic_frame_is_a_plausible_rgbd_image() -> Result<()> {
        let (rgb, depth) = synthetic_frame(96, 64, 3)?;
        assert_eq!((rgb.height, rgb.width, depth.height, depth.width), (64, 96, 64, 96));
        let valid: Vec<f32> = depth.mm.iter().copied().filter(|v| *v > 0.0).collect();
        assert!(valid.len() > depth.mm.len() / 2, "mostly valid depth");
        // A tabletop seen from a robot: tens of centimetres to a few metres.
        assert!(valid.iter().all(|v| (100.0..5000.0).contains(v)), "depth in mm");
        let mean = rgb.rgb.iter().map(|&v| v as f64).sum::<f64>() / rgb.rgb.len() as f64;
        assert!(mean > 5.0 && mean < 250.0, "colour image is not blank (mean {mean})");
        Ok(())
    }

    #[test]
    fn the_comparison_table_has_a_column_per_run_and_the_min_times() {
        let run = |secs: u64| PipelineTimings {
            samples: vec![vec![StageSample { wall: Duration::from_millis(secs), cpu: Duration::ZERO }; PIPELINE_STAGES.len()]; 2],
            warmup: Duration::ZERO,
            num_proposals: 1,
            num_detections: 1,
        };
        let t = comparison_table(&[("100 det.".into(), run(500)), ("20 det.".into(), run(250))]);
        assert!(t.lines().next().unwrap().contains("100 det.") && t.contains("20 det."));
        let total = t.lines().find(|l| l.starts_with("total")).unwrap();
        assert!(total.contains("3.000") && total.contains("1.500"), "{t}");
    }

    #[test]
    fn full_size_pipeline_reports_every_stage_with_forced_detections() -> Result<()> {
        // The full-size RGB-D network on a small frame, so the test stays quick.
        let mut cfg = presets::rgbd();
        cfg.input.img_size = (128, 96);
        cfg.roi_heads.score_thresh_test = 0.0;
        cfg.roi_heads.detections_per_image = 4;
        let dev = Device::Cpu;
        let predictor = Predictor::from_net(UoaisNet::load(&cfg, RandomWeights::seeded(1, DType::F32, &dev))?, &dev)?;
        let (rgb, depth) = synthetic_frame(128, 96, 1)?;
        let t = time_pipeline(&predictor, Some(&rgb), Some(&depth), 2)?;
        assert_eq!(t.samples.len(), 2);
        assert!(t.num_proposals > 0 && t.num_detections > 0 && t.num_detections <= 4, "{t:?}");
        for row in &t.samples {
            assert_eq!(row.len(), PIPELINE_STAGES.len());
            // Every stage up to the mask heads does real work on every iteration.
            for (name, s) in PIPELINE_STAGES.iter().zip(row).take(5) {
                assert!(s.wall > Duration::ZERO, "{name} took no time");
            }
        }
        let table = t.table();
        for name in PIPELINE_STAGES.iter().chain(&["total"]) {
            assert!(table.lines().any(|l| l.starts_with(name)), "{name} missing from\n{table}");
        }
        Ok(())
    }
}
