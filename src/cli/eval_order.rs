//! `uoais eval-order`: occlusion-order accuracy, edge precision/recall/F and plan correctness of
//! saved predictions (or of the ground truth itself, optionally perturbed) against the exact
//! occlusion relations of a `uoais synth` dataset (OSD or UOAIS-Sim layout).

use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use uoais::eval::order::{evaluate_order, OrderMetrics, OrderOptions, OrderPredictions, Perturbation};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A dataset written by `uoais synth` (either layout).
    #[arg(long)]
    pub root: PathBuf,
    /// Folder of predictions files `<key>.json` (`uoais infer --dir ROOT --out DIR` writes them
    /// for the OSD layout).
    #[arg(long, required_unless_present = "from_ground_truth")]
    pub predictions: Option<PathBuf>,
    /// Score the ground-truth masks as predictions (the metric's own check: 100 % without
    /// --perturb).
    #[arg(long, conflicts_with = "predictions")]
    pub from_ground_truth: bool,
    /// With --from-ground-truth: none, erode:N, dilate:N, amodal-dilate:N (pixels) or drop:P.
    #[arg(long, default_value = "none", requires = "from_ground_truth")]
    pub perturb: Perturbation,
    /// Seed of drop:P.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Rebuild the graphs from the masks even where the predictions files hold one.
    #[arg(long)]
    pub rebuild_graph: bool,
    /// Do not use the depth images when building graphs.
    #[arg(long)]
    pub no_depth: bool,
    /// Minimum overlap (pixels) for an edge (predicted graph and ground truth alike).
    #[arg(long, default_value_t = uoais::GraphOptions::default().min_pixels)]
    pub min_pixels: u64,
    /// Visible-mask IoU for a prediction to match a ground-truth instance.
    #[arg(long, default_value_t = 0.5)]
    pub match_iou: f64,
    /// UOAIS-Sim layout: the split.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Write the predictions scored (with their occlusion graph) to DIR/<key>.json: with
    /// --from-ground-truth, predictions files to try `uoais plan` on.
    #[arg(long)]
    pub save_predictions: Option<PathBuf>,
    /// Report JSON (totals, rates and per-image counts).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{:.1} %", 100.0 * v))
}

/// The table printed for one report.
pub fn table(m: &OrderMetrics) -> String {
    let rows = [
        ("order accuracy (matched pairs)", pct(m.order_accuracy)),
        ("order accuracy (all GT pairs)", pct(m.order_accuracy_all)),
        ("edge precision", pct(m.edge_precision)),
        ("edge recall", pct(m.edge_recall)),
        ("edge F", pct(m.edge_f)),
        ("graph plan correct", pct(m.graph_plan_correct)),
        ("paper plan sufficient", pct(m.paper_plan_sufficient)),
        ("paper extra removals / plan", m.paper_extra_per_plan.map_or("-".into(), |v| format!("{v:.2}"))),
        ("unoccluded target: empty plan", pct(m.unoccluded_empty_plan)),
    ];
    rows.iter().map(|(k, v)| format!("  {k:<32} {v:>8}")).collect::<Vec<_>>().join("\n")
}

pub fn run(a: Args) -> Result<()> {
    if !(0.0..=1.0).contains(&a.match_iou) {
        bail!("--match-iou {} is not in [0, 1]", a.match_iou);
    }
    let preds = match (&a.predictions, a.from_ground_truth) {
        (Some(dir), false) => OrderPredictions::Dir { dir: dir.clone(), rebuild: a.rebuild_graph },
        (_, true) => OrderPredictions::GroundTruth { perturb: a.perturb, seed: a.seed },
        (None, false) => bail!("give --predictions DIR or --from-ground-truth"),
    };
    let mut opts = OrderOptions { match_iou: a.match_iou, use_depth: !a.no_depth, split: a.split.clone(), save_predictions: a.save_predictions.clone(), ..Default::default() };
    opts.graph.min_pixels = a.min_pixels;
    let r = evaluate_order(&a.root, &preds, &opts)?;
    let c = &r.counts;
    println!(
        "{} images ({}), {} GT instances, {} predicted, {} matched; {} GT edges ({} one-way pairs, {} mutual), {} predicted edges",
        c.images, r.layout, c.gt_instances, c.pred_instances, c.matched, c.gt_edges, c.gt_pairs, c.mutual_gt_pairs, c.pred_edges
    );
    println!("predictions: {}\n{}", r.predictions, table(&r.metrics));
    if let Some(out) = &a.out {
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        uoais::util::atomic::write_atomic(out, serde_json::to_string_pretty(&r)?.as_bytes()).with_context(|| format!("cannot write {}", out.display()))?;
        println!("report: {}", out.display());
    }
    Ok(())
}
