//! [`super::ConvPolicy::trace`]: one stderr line per convolution (shapes, direct-convolution
//! GFLOP, wall and process-CPU seconds), to see where a forward pass spends its conv time.

use candle_core::{Result, Tensor};
use std::time::Instant;

use super::ConvSpec;
use crate::util::timing::process_cpu_time;

pub(super) fn timed(x: &Tensor, weight: &Tensor, spec: ConvSpec, f: impl FnOnce() -> Result<Tensor>) -> Result<Tensor> {
    let (cpu0, t0) = (process_cpu_time(), Instant::now());
    let y = f()?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (cpu0, process_cpu_time()) {
        (Some(a), Some(b)) => b.saturating_sub(a).as_secs_f64(),
        _ => f64::NAN,
    };
    let macs = y.elem_count() * weight.dims()[1..].iter().product::<usize>();
    eprintln!(
        "conv {:?} * {:?} stride {} pad {} -> {:?}: {:.3} GFLOP, wall {wall:.4} s, cpu {cpu:.4} s",
        x.dims(),
        weight.dims(),
        spec.stride,
        spec.padding,
        y.dims(),
        2.0 * macs as f64 / 1e9
    );
    Ok(y)
}
