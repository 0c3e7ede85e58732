//! `uoais parity FIXTURE_DIR [--out FILE.safetensors]`: every stage against a golden fixture;
//! `uoais parity MODEL_DIR --train STEP_DIR`: one training step against a golden step;
//! `--gradients`: f64 finite differences of the modules, or with `--train` of the whole loss.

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
    /// Check gradients against f64 central finite differences instead (independent of the
    /// reference): every module on the model fixture's stage inputs; with --train, the whole
    /// training loss of the step (sampling, proposals and targets frozen).
    #[arg(long, conflicts_with = "reference_proposals")]
    pub gradients: bool,
    /// With --gradients --train: how many trainable tensors of each module to check (spread
    /// over the module; 0 = every one).
    #[arg(long, default_value_t = 0, requires = "gradients")]
    pub tensors_per_module: usize,
    /// With --gradients --train: the central-difference step h.
    #[arg(long, default_value_t = uoais_dev::gradcheck_loss::DEFAULT_STEP, requires = "gradients")]
    pub fd_step: f64,
    /// Measure how far the f32 training step's gradient norms are from the exact f64 step's
    /// (FIXTURE's weights), on the step of --train or on the first --images scenes of a
    /// UOAIS-Sim folder (--scenes).
    #[arg(long, conflicts_with_all = ["gradients", "reference_proposals"])]
    pub precision_spread: bool,
    /// With --precision-spread: a UOAIS-Sim root (`uoais synth` output) whose scenes are used.
    #[arg(long, requires = "precision_spread", conflicts_with = "train")]
    pub scenes: Option<PathBuf>,
    /// With --scenes: how many scenes (one step each).
    #[arg(long, default_value_t = 4, requires = "scenes")]
    pub images: usize,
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
    if a.precision_spread {
        return precision_spread(&a);
    }
    if let (true, Some(step)) = (a.gradients, &a.train) {
        let check = uoais_dev::gradcheck_loss::run(&a.fixture, step, a.tensors_per_module, a.fd_step)?;
        print!("{}", uoais_dev::gradcheck_loss::table(&check));
        let bad = check.problems();
        if !bad.is_empty() {
            bail!("autograd and finite differences disagree: {}", bad.join("; "));
        }
        return Ok(());
    }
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

fn precision_spread(a: &Args) -> Result<()> {
    use uoais_dev::precision_spread::{on_scenes, on_step, table};
    let runs = match (&a.train, &a.scenes) {
        (Some(step), _) => on_step(&a.fixture, step)?,
        (None, Some(root)) => on_scenes(&a.fixture, root, a.images)?,
        (None, None) => bail!("--precision-spread needs --train STEP_DIR or --scenes SIM_ROOT"),
    };
    let (labels, steps): (Vec<String>, Vec<_>) = runs.into_iter().unzip();
    print!("{}", table(&labels, &steps));
    println!("(`f32`: our f32 training step vs the exact f64 step; `1e-7`: the exact step at weights × (1 + 1e-7·u) vs the exact step)");
    Ok(())
}
