//! `uoais parity FIXTURE_DIR [--out FILE.safetensors]`: every stage against a golden fixture;
//! `uoais parity MODEL_DIR --train STEP_DIR`: one training step against a golden step.

use anyhow::{bail, Result};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Fixture folder (layout of tests/fixtures/tiny_rgbd: activations.safetensors,
    /// model_final.pth — or recipe.json + small_tensors.safetensors —, config.yaml, rgb.png,
    /// depth.png). Stages whose reference tensors it lacks are listed as skipped. With
    /// `--train`: the model fixture whose weights the training step starts from.
    pub fixture: PathBuf,
    /// Compare one training step instead: a step fixture folder (layout of
    /// tests/fixtures/train_rgbd; its config.yaml is the run's configuration).
    #[arg(long)]
    pub train: Option<PathBuf>,
    /// With --train: feed the fixture's RPN proposals instead of ours.
    #[arg(long, requires = "train")]
    pub reference_proposals: bool,
    /// Check every module's gradients against f64 central finite differences on the model
    /// fixture instead (independent of the reference).
    #[arg(long, conflicts_with = "train")]
    pub gradients: bool,
    /// Write our tensors under the reference's names to this safetensors file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Config preset or YAML instead of FIXTURE/config.yaml.
    #[arg(long)]
    pub config: Option<String>,
    /// Where the model (and the step) runs: `cpu`, or `cuda` (GPU 0; a build with `--features
    /// cuda`). The reference tensors go to the same device; the tolerances are the same.
    #[arg(long, value_enum, default_value_t, conflicts_with = "gradients")]
    pub device: super::common::DeviceKind,
}

pub fn run(a: Args) -> Result<()> {
    if a.gradients {
        let results = uoais_dev::gradcheck::run(&a.fixture)?;
        print!("{}", uoais_dev::gradcheck::table(&results));
        return Ok(());
    }
    let device = super::common::open_device(a.device)?;
    if let Some(step) = &a.train {
        let report = uoais_dev::parity::train_step::run_train_step_on(step, &a.fixture, a.reference_proposals, &device)?;
        print!("{}", report.table());
        let problems = report.problems();
        if !problems.is_empty() {
            bail!("the training step differs: {}", problems.join("; "));
        }
        return Ok(());
    }
    let cfg = a.config.as_deref().map(uoais::config::yaml::resolve_config).transpose()?;
    let run = uoais_dev::parity::run_on(&a.fixture, cfg, &device)?;
    print!("{}", run.report.table());
    if let Some(out) = &a.out {
        uoais_dev::parity::write_tensors(out, &run.tensors)?;
        println!("wrote {} tensors to {}", run.tensors.len(), out.display());
    }
    let problems = run.report.problems();
    if !problems.is_empty() {
        bail!("{} of {} checks failed:\n{}", problems.len(), run.report.compared(), problems.join("\n"));
    }
    Ok(())
}
