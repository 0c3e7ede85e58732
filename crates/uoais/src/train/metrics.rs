//! Training metrics: a JSON-lines log (one record per logged iteration) and a loss-curve PNG.

use crate::util::pixel_font::{advance, draw_text};
use crate::util::atomic::write_atomic;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// 0-based iteration index.
    pub iteration: u64,
    pub lr: f64,
    pub total_loss: f32,
    /// Loss terms in loss-dict order.
    pub losses: Vec<(String, f32)>,
    /// Wall time of the iteration (forward, backward, step), seconds.
    pub time: f64,
    /// Time the loop waited for data, seconds.
    pub data_time: f64,
}

pub struct MetricsLog {
    path: PathBuf,
    pub history: Vec<Record>,
}

impl MetricsLog {
    /// Opens `dir/metrics.jsonl`, keeping the records before `resume_from` (a resumed run
    /// rewrites what the interrupted run logged after its last checkpoint).
    pub fn open(dir: &Path, resume_from: u64) -> Result<Self> {
        let path = dir.join("metrics.jsonl");
        let history = keep_before::<Record>(&path, resume_from, |r| r.iteration, "a metrics record")?;
        Ok(MetricsLog { path, history })
    }

    pub fn append(&mut self, r: Record) -> Result<()> {
        append_line(&self.path, &r)?;
        self.history.push(r);
        Ok(())
    }

    /// Writes the loss curves (log scale) of the history to `path`.
    pub fn plot(&self, path: &Path) -> Result<()> {
        plot_losses(&self.history, path)
    }
}

/// Rewrites the JSON-lines file `path` with only its rows whose iteration is before
/// `resume_from` (none for a fresh run, `resume_from` = 0) and returns them: a resumed run
/// logs again what the interrupted run logged after its last checkpoint.
pub fn keep_before<T: Serialize + for<'de> Deserialize<'de>>(
    path: &Path,
    resume_from: u64,
    iteration: impl Fn(&T) -> u64,
    what: &str,
) -> Result<Vec<T>> {
    let mut kept = Vec::new();
    if path.exists() && resume_from > 0 {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let r: T = serde_json::from_str(line).with_context(|| format!("{}:{}: not {what}", path.display(), i + 1))?;
            if iteration(&r) < resume_from {
                kept.push(r);
            }
        }
    }
    let mut bytes = Vec::new();
    for r in &kept {
        serde_json::to_writer(&mut bytes, r)?;
        bytes.push(b'\n');
    }
    write_atomic(path, &bytes)?;
    Ok(kept)
}

/// Appends one JSON line to `path`.
pub fn append_line<T: Serialize>(path: &Path, row: &T) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .with_context(|| format!("cannot append to {}", path.display()))?;
    let mut line = serde_json::to_vec(row)?;
    line.push(b'\n');
    f.write_all(&line).with_context(|| format!("cannot append to {}", path.display()))?;
    Ok(())
}

const COLOURS: [[u8; 3]; 8] = [
    [0, 0, 0],
    [230, 25, 75],
    [60, 180, 75],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 240, 240],
    [240, 50, 230],
];

/// Black: total loss; colours: the terms in loss-dict order (legend top right). y is log10
/// (decades labelled), x the iteration.
pub fn plot_losses(history: &[Record], path: &Path) -> Result<()> {
    let (w, h, m) = (900u32, 540u32, 40u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let mut series: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for r in history {
        if r.total_loss > 0.0 && r.total_loss.is_finite() {
            series[0].push((r.iteration as f64, (r.total_loss as f64).log10()));
        }
        for (k, (_, v)) in r.losses.iter().enumerate() {
            if series.len() <= k + 1 {
                series.push(Vec::new());
            }
            if *v > 0.0 && v.is_finite() {
                series[k + 1].push((r.iteration as f64, (*v as f64).log10()));
            }
        }
    }
    let pts = series.iter().flatten();
    let (x0, x1) = pts.clone().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts.fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    if x0 <= x1 {
        let (y0, y1) = (y0.floor(), y1.ceil().max(y0.floor() + 1.0));
        let sx = |x: f64| m as f64 + (x - x0) / (x1 - x0).max(1.0) * (w - 2 * m) as f64;
        let sy = |y: f64| (h - m) as f64 - (y - y0) / (y1 - y0) * (h - 2 * m) as f64;
        let grey = image::Rgb([90, 90, 90]);
        // decade grid lines, labelled in the left margin
        let mut d = y0;
        while d <= y1 {
            let yy = sy(d).round() as u32;
            for x in m..w - m {
                img.put_pixel(x, yy.min(h - 1), image::Rgb([220, 220, 220]));
            }
            draw_text(&mut img, 2, yy.saturating_sub(5), &format!("1e{}", d as i64), 2, grey);
            d += 1.0;
        }
        for (k, s) in series.iter().enumerate() {
            let c = image::Rgb(COLOURS[k % COLOURS.len()]);
            for seg in s.windows(2) {
                line(&mut img, (sx(seg[0].0), sy(seg[0].1)), (sx(seg[1].0), sy(seg[1].1)), c);
            }
        }
        draw_text(&mut img, m, h - m + 6, &format!("{}", x0 as u64), 2, grey);
        let last = format!("{}", x1 as u64);
        draw_text(&mut img, (w - m).saturating_sub(advance(2) * last.len() as u32), h - m + 6, &last, 2, grey);
        draw_text(&mut img, w / 2 - advance(2) * 4, h - m + 6, "iteration", 2, grey);
        // Legend, top right: one row per series in drawing order.
        let names = std::iter::once("total".to_string())
            .chain(history.last().map(|r| r.losses.iter().map(|(n, _)| n.trim_start_matches("loss_").to_string()).collect::<Vec<_>>()).unwrap_or_default());
        for (k, name) in names.enumerate() {
            let y = m + 4 + 14 * k as u32;
            let x = w - m - advance(2) * 13;
            let c = image::Rgb(COLOURS[k % COLOURS.len()]);
            for dx in 0..14 {
                for dy in 4..7 {
                    img.put_pixel(x + dx, y + dy, c);
                }
            }
            draw_text(&mut img, x + 20, y, &name, 2, image::Rgb([0, 0, 0]));
        }
    }
    for x in m..w - m {
        img.put_pixel(x, h - m, image::Rgb([0, 0, 0]));
    }
    for y in m..=h - m {
        img.put_pixel(m, y, image::Rgb([0, 0, 0]));
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .context("cannot encode the loss curve")?;
    write_atomic(path, &bytes)
}

fn line(img: &mut image::RgbImage, a: (f64, f64), b: (f64, f64), c: image::Rgb<u8>) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_curve_plots_every_series_with_a_legend() -> Result<()> {
        let history: Vec<Record> = (0..30)
            .map(|i| Record {
                iteration: i * 10,
                lr: 1e-3,
                total_loss: 40.0 / (1.0 + i as f32),
                losses: vec![("loss_cls".into(), 0.5 / (1.0 + i as f32)), ("loss_rpn_loc".into(), 0.03)],
                time: 1.0,
                data_time: 0.0,
            })
            .collect();
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("loss_curve.png");
        plot_losses(&history, &path)?;
        let img = image::open(&path)?.to_rgb8();
        let has = |c: [u8; 3]| img.pixels().any(|p| p.0 == c);
        // Each series' colour appears (lines and legend swatches).
        for c in &COLOURS[..3] {
            assert!(has(*c), "colour {c:?} missing");
        }
        Ok(())
    }
}
