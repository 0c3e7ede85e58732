//! Impossible synthetic-data settings are refused with an error, never a panic.

mod common;
use common::mutants::*;

#[test]
fn synth_settings_refused() {
    use uoais::synth::{write_dataset, DatasetOptions, Layout, SynthConfig};
    let tmp = tempfile::tempdir().unwrap();
    type Tweak = fn(&mut SynthConfig);
    let tweaks: [(&str, Tweak); 6] = [
        ("mesh fraction NaN", |c| c.mesh_fraction = f64::NAN),
        ("mesh fraction 2", |c| c.mesh_fraction = 2.0),
        ("focal 0", |c| c.focal = Some(0.0)),
        ("focal NaN", |c| c.focal = Some(f64::NAN)),
        ("2x2 image", |c| (c.width, c.height) = (2, 2)),
        ("5..=3 objects", |c| (c.min_objects, c.max_objects) = (5, 3)),
    ];
    let mut p = Panics::default();
    for (label, tweak) in tweaks {
        let mut config = SynthConfig::default();
        tweak(&mut config);
        let o = DatasetOptions { out: tmp.path().join("out"), num: 1, seed: 1, split: "train".into(), layout: Layout::UoaisSim, config, threads: Some(1), preview: 0, progress: false };
        if p.run(label, None, || write_dataset(&o)).is_some() {
            p.cases.push(format!("{label}: accepted"));
        }
    }
    p.finish("synth settings");
}
