//! `uoais parity FIXTURE_DIR [--out FILE.safetensors]`: every stage against a golden fixture.

use anyhow::{bail, Result};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Fixture folder (layout of tests/fixtures/tiny_rgbd: activations.safetensors,
    /// model_final.pth — or recipe.json + small_tensors.safetensors —, config.yaml, rgb.png,
    /// depth.png). Stages whose reference tensors it lacks are listed as skipped.
    pub fixture: PathBuf,
    /// Write our tensors under the reference's names to this safetensors file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Config preset or YAML instead of FIXTURE/config.yaml.
    #[arg(long)]
    pub config: Option<String>,
}

pub fn run(a: Args) -> Result<()> {
    let cfg = a.config.as_deref().map(uoais::config::yaml::resolve_config).transpose()?;
    let run = uoais_dev::parity::run(&a.fixture, cfg)?;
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
