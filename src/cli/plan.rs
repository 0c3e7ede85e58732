//! `uoais plan`: which objects to remove, in which order, before grasping a target — from a
//! saved predictions file (`uoais infer`'s JSON) and its occlusion graph (recomputed from the
//! masks when the file has none). Writes the plan JSON and a PNG with the order numbered.

use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::PathBuf;
use uoais::output::predictions::ImagePredictions;
use uoais::scene::{plan_for_instances, Rule, Target};
use uoais::{build_graph, output, GraphOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// A predictions file (`uoais infer` writes OUT/<stem>.json).
    #[arg(long)]
    pub predictions: PathBuf,
    /// The target's instance index (its position in the file's `instances`).
    #[arg(long, conflicts_with = "target_point", required_unless_present = "target_point")]
    pub target: Option<usize>,
    /// The target as a pixel `X,Y` of the predictions' frame: the object seen there, or the
    /// object whose hidden part is there.
    #[arg(long, value_parser = parse_point)]
    pub target_point: Option<(usize, usize)>,
    /// `graph`: remove exactly the target's transitive occluders, leaves first, nearest first;
    /// `paper`: the paper's demo rule, remove the nearest unoccluded object until the target is
    /// unoccluded (nearest = visible centroid closest to the target's amodal centroid, pixels).
    #[arg(long, value_enum, default_value = "graph")]
    pub rule: Rule,
    /// Plan JSON to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The picture (default: the --out path with `.png`): left the occlusion graph (arrows
    /// occluder → occludee, each object's layer, 0 = nothing in front), right the target
    /// (green) and the objects to remove numbered in order (red).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Colour image to draw on (default: the masks on a dark background).
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// Rebuild the occlusion graph from the masks (without depth) even when the file holds one.
    #[arg(long)]
    pub rebuild_graph: bool,
}

fn parse_point(s: &str) -> Result<(usize, usize), String> {
    let (x, y) = s.split_once(',').ok_or_else(|| format!("expected X,Y (pixels), got {s:?}"))?;
    let p = |v: &str| v.trim().parse::<usize>().map_err(|_| format!("expected X,Y with non-negative integer pixels, got {s:?}"));
    Ok((p(x)?, p(y)?))
}

pub fn run(a: Args) -> Result<()> {
    let preds = ImagePredictions::read(&a.predictions)?;
    let inst = output::to_instances(&preds).with_context(|| format!("cannot decode {}", a.predictions.display()))?;
    let graph = match &preds.occlusion_graph {
        Some(g) if !a.rebuild_graph && g.num_instances == inst.len() => g.clone(),
        _ => build_graph(&inst, None, &GraphOptions::default()),
    };
    let target = match (a.target, a.target_point) {
        (Some(i), _) => Target::Index(i),
        (None, Some((x, y))) => Target::Point(x, y),
        (None, None) => bail!("give --target N or --target-point X,Y"),
    };
    let plan = plan_for_instances(&inst, &graph, target, a.rule).with_context(|| format!("cannot plan on {}", a.predictions.display()))?;
    let record = json!({
        "predictions": a.predictions.display().to_string(),
        "image": preds.image,
        "target": plan.target,
        "target_point": a.target_point.map(|(x, y)| [x, y]),
        "rule": a.rule.name(),
        "target_occluded": plan.target_occluded,
        "required": plan.required,
        "steps": plan.steps,
        "nearest": "image distance (pixels) from the candidate's visible-mask centroid to the target's amodal-mask centroid",
    });
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&a.out, serde_json::to_string_pretty(&record)?).with_context(|| format!("cannot write {}", a.out.display()))?;
    let png = a.png.clone().unwrap_or_else(|| a.out.with_extension("png"));
    let background = match &a.rgb {
        Some(p) => image::open(p).with_context(|| format!("cannot read {}", p.display()))?.to_rgb8(),
        None => {
            let (h, w) = inst.image_size;
            let mut img = image::RgbImage::from_pixel(w as u32, h as u32, image::Rgb([40, 40, 40]));
            for m in &inst.visible_masks {
                for (y, x) in m.ones() {
                    img.put_pixel(x as u32, y as u32, image::Rgb([150, 150, 150]));
                }
            }
            img
        }
    };
    // Left: the occlusion graph (arrows occluder → occludee, layer numbers); right: the plan.
    let mut left = background.clone();
    output::draw_occlusion_graph(&mut left, &inst, &graph);
    let right = output::draw_plan(&background, &inst, &plan)?;
    let mut pic = image::RgbImage::new(2 * left.width(), left.height());
    image::imageops::replace(&mut pic, &left, 0, 0);
    image::imageops::replace(&mut pic, &right, i64::from(left.width()), 0);
    output::write_png_image(&png, &pic)?;
    let order: Vec<String> = plan.order().iter().map(|i| i.to_string()).collect();
    if plan.steps.is_empty() {
        println!("target {} is not occluded: nothing to remove -> {}, {}", plan.target, a.out.display(), png.display());
    } else {
        println!("target {} ({} rule): remove {} -> {}, {}", plan.target, a.rule.name(), order.join(", "), a.out.display(), png.display());
    }
    Ok(())
}
