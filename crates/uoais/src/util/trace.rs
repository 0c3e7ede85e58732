//! Optional recording of intermediate tensors under the golden fixtures' names
//! (`backbone.rgb.res2`, `fpn.p3`, `mask.visible.logits`, …), so the parity harness can compare
//! any stage without the model code knowing about fixtures.

use candle_core::Tensor;

#[derive(Debug, Default)]
pub struct Trace {
    enabled: bool,
    tensors: Vec<(String, Tensor)>,
}

impl Trace {
    /// A trace that records nothing (the normal inference path).
    pub fn off() -> Self {
        Trace { enabled: false, tensors: Vec::new() }
    }

    pub fn on() -> Self {
        Trace { enabled: true, tensors: Vec::new() }
    }

    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// Records `t` under `name` (a cheap reference-counted clone; nothing is copied).
    pub fn record(&mut self, name: &str, t: &Tensor) {
        if self.enabled {
            self.tensors.push((name.to_string(), t.clone()));
        }
    }

    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.iter().rev().find(|(n, _)| n == name).map(|(_, t)| t)
    }

    pub fn into_tensors(self) -> Vec<(String, Tensor)> {
        self.tensors
    }
}
