//! Stage-fed parity of the backbones and the FPN against the golden fixtures
//! (`tests/fixtures/tiny_rgbd`, `tiny_depth`; override with `UOAIS_FIXTURE_TINY_RGBD` / `_DEPTH`).
//! Run with `-- --nocapture` to see the per-tensor table.

use anyhow::{Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;
use std::collections::HashMap;

use uoais::config::{presets, UoaisConfig};
use uoais::modeling::backbone::Backbone;
use uoais_dev::fixture::{compare, test_fixture_dir, Comparison, Fixture, REL_TOL};
use uoais::util::trace::Trace;

fn load_backbone(fx: &Fixture, cfg: &UoaisConfig) -> Result<Backbone> {
    let path = fx.path("model_final.pth");
    let tensors = candle_core::pickle::read_all_with_key(&path, Some("model"))
        .with_context(|| format!("reading {}", path.display()))?;
    let map: HashMap<String, Tensor> = tensors.into_iter().collect();
    let vb = VarBuilder::from_tensors(map, DType::F32, &Device::Cpu);
    Ok(Backbone::load(cfg, vb.pp("backbone"))?)
}

/// The model input (1,C,H,W): concat of the fixture's uint8 HWC images, float, minus the
/// config's PIXEL_MEAN, divided by PIXEL_STD (the fixture's size is a multiple of 32: no pad).
fn model_input(fx: &Fixture, cfg: &UoaisConfig) -> Result<Tensor> {
    let depth = fx.get("input.depth_normalized_uint8")?;
    let hwc =
        if cfg.input.depth_only { depth.clone() } else { Tensor::cat(&[fx.get("input.rgb_bgr_uint8")?, depth], 2)? };
    let c = hwc.dim(2)?;
    let mean = Tensor::new(cfg.input.pixel_mean.as_slice(), &Device::Cpu)?.reshape((c, 1, 1))?;
    let std = Tensor::new(cfg.input.pixel_std.as_slice(), &Device::Cpu)?.reshape((c, 1, 1))?;
    let chw = hwc.to_dtype(DType::F32)?.permute((2, 0, 1))?;
    Ok(chw.broadcast_sub(&mean)?.broadcast_div(&std)?.unsqueeze(0)?)
}

struct Report(Vec<Comparison>);

impl Report {
    fn check(&mut self, label: &str, name: &str, ours: &Tensor, fx: &Fixture) -> Result<()> {
        let mut c = compare(name, ours, fx.get(name)?, REL_TOL)?;
        c.name = format!("{label} {name}");
        println!("{c}");
        self.0.push(c);
        Ok(())
    }

    fn assert_ok(&self) {
        let bad: Vec<_> = self.0.iter().filter(|c| !c.ok()).map(|c| c.name.clone()).collect();
        assert!(bad.is_empty(), "out of tolerance: {bad:?}");
        assert!(!self.0.is_empty());
    }
}

/// Each ResNet stage, each fusion conv and the FPN fed with the reference's own input, plus
/// the whole chain from the image; every `backbone.*` and `fpn.*` tensor of the fixture.
fn check_fixture(name: &str, cfg: UoaisConfig) -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir(name))?;
    let bb = load_backbone(&fx, &cfg)?;
    let x = model_input(&fx, &cfg)?;
    let mut report = Report(Vec::new());

    // Chained: image → every backbone tensor → FPN.
    let mut trace = Trace::on();
    let out = bb.forward(&x, &mut trace)?;
    assert_eq!(out.levels.len(), 5);
    let mut names: Vec<&String> =
        fx.tensors.keys().filter(|n| n.starts_with("backbone.") || n.starts_with("fpn.")).collect();
    names.sort();
    assert!(names.len() >= 10, "fixture {name} lists too few backbone/fpn tensors: {names:?}");
    for n in &names {
        let ours = trace.get(n).with_context(|| format!("our trace has no `{n}`"))?;
        report.check("chained ", n, ours, &fx)?;
    }

    // Stage-fed: every stage from the reference's input of that stage.
    for net in bb.resnets() {
        let stem_in = if bb.in_channels() == 6 {
            let off = if net.stem_trace_name().starts_with("backbone.depth") { 3 } else { 0 };
            x.narrow(1, off, 3)?
        } else {
            x.clone()
        };
        report.check("fed     ", &net.stem_trace_name(), &net.stem(&stem_in)?, &fx)?;
        let mut prev = net.stem_trace_name();
        for k in 2..=5 {
            let name = net.stage_trace_name(k);
            report.check("fed     ", &name, &net.stage(k, fx.get(&prev)?)?, &fx)?;
            prev = name;
        }
    }
    let fpn_in: Vec<Tensor> = match bb.fusion() {
        Some(fusion) => {
            let get = |prefix: &str, sep: &str| -> Result<Vec<Tensor>> {
                (2..=5).map(|k| Ok(fx.get(&format!("{prefix}{sep}{k}"))?.clone())).collect()
            };
            let mut t = Trace::on();
            let fused = fusion.forward(&get("backbone.rgb.res", "")?, &get("backbone.depth.res", "_")?, &mut t)?;
            for (i, f) in fused.iter().enumerate() {
                report.check("fed     ", &format!("backbone.fused.res{}", i + 2), f, &fx)?;
            }
            (2..=5).map(|k| Ok(fx.get(&format!("backbone.fused.res{k}"))?.clone())).collect::<Result<_>>()?
        }
        None => (2..=5).map(|k| Ok(fx.get(&format!("backbone.res{k}"))?.clone())).collect::<Result<_>>()?,
    };
    let fpn = bb.fpn().forward(&fpn_in, &mut Trace::off())?;
    for k in 2..=6 {
        report.check("fed     ", &format!("fpn.p{k}"), fpn.p(k)?, &fx)?;
    }
    report.assert_ok();
    Ok(())
}

#[test]
fn tiny_rgbd_backbone_and_fpn_match_reference() -> Result<()> {
    check_fixture("tiny_rgbd", presets::tiny_rgbd())
}

#[test]
fn tiny_depth_backbone_and_fpn_match_reference() -> Result<()> {
    check_fixture("tiny_depth", presets::tiny_depth())
}

/// Other image sizes: 512×384, and 500×370 padded to 544×384 (the next multiples of 32).
#[test]
fn other_input_sizes_give_the_right_shapes() -> Result<()> {
    let fx = Fixture::open(&test_fixture_dir("tiny_rgbd"))?;
    let cfg = presets::tiny_rgbd();
    let bb = load_backbone(&fx, &cfg)?;
    for (w, h, pw, ph) in [(512usize, 384usize, 512usize, 384usize), (500, 370, 512, 384)] {
        let x = Tensor::randn(0f32, 50., (1, 6, h, w), &Device::Cpu)?;
        let x = x.pad_with_zeros(2, 0, ph - h)?.pad_with_zeros(3, 0, pw - w)?;
        let out = bb.forward(&x, &mut Trace::off())?;
        for (i, s) in [4usize, 8, 16, 32, 64].into_iter().enumerate() {
            let want = [1, cfg.backbone.fpn_out_channels, ph.div_ceil(s), pw.div_ceil(s)];
            assert_eq!(out.levels[i].dims(), want, "p{} of {w}×{h}", i + 2);
        }
    }
    // Unpadded sizes are an error, not a panic.
    assert!(bb.forward(&Tensor::zeros((1, 6, 370, 500), DType::F32, &Device::Cpu)?, &mut Trace::off()).is_err());
    Ok(())
}
