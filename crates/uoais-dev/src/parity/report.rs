//! The checks a parity run produces and their table.

use crate::fixture::Comparison;

/// One line of the parity table.
#[derive(Debug, Clone)]
pub enum Check {
    /// A float tensor under the relative rule (`util::fixture::compare`).
    Float(Comparison),
    /// An integer / uint8 tensor that must be identical.
    Exact { name: String, shape: Vec<usize>, differing: usize },
    /// Masks compared per instance by IoU.
    MaskIou { name: String, count: usize, min_iou: f64, differing_pixels: usize, threshold: f64 },
    /// A set of rows matched one-to-one (proposals, final instances).
    Matched { name: String, matched: usize, expected: usize, ours: usize, detail: String },
    /// A check the fixture has no reference for (a trimmed fixture): listed, never a failure.
    Skipped { name: String, reason: String },
}

impl Check {
    pub fn name(&self) -> &str {
        match self {
            Check::Float(c) => &c.name,
            Check::Exact { name, .. } | Check::MaskIou { name, .. } | Check::Matched { name, .. } | Check::Skipped { name, .. } => name,
        }
    }

    pub fn ok(&self) -> bool {
        match self {
            Check::Float(c) => c.ok(),
            Check::Exact { differing, .. } => *differing == 0,
            Check::MaskIou { min_iou, threshold, count, .. } => *count == 0 || *min_iou >= *threshold,
            Check::Matched { matched, expected, ours, .. } => matched == expected && ours == expected,
            Check::Skipped { .. } => true,
        }
    }

    pub fn skipped(&self) -> bool {
        matches!(self, Check::Skipped { .. })
    }
}

impl std::fmt::Display for Check {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let verdict = if self.ok() { "ok" } else { "FAIL" };
        match self {
            Check::Float(c) => write!(f, "{c}"),
            Check::Exact { name, shape, differing } => write!(
                f,
                "{:<36} {:<18} differing {:>8}  (exact)         {verdict}",
                name,
                format!("{shape:?}"),
                differing
            ),
            Check::MaskIou { name, count, min_iou, differing_pixels, threshold } => write!(
                f,
                "{:<36} {:<18} min IoU {min_iou:.5} ({differing_pixels} px differ)  ≥ {threshold}  {verdict}",
                name,
                format!("{count} masks"),
            ),
            Check::Matched { name, matched, expected, ours, detail } => write!(
                f,
                "{:<36} {:<18} matched {matched}/{expected} (ours {ours}) {detail}  {verdict}",
                name, ""
            ),
            Check::Skipped { name, reason } => write!(f, "{name:<36} {:<18} skipped: {reason}", ""),
        }
    }
}

/// All checks of one fixture.
#[derive(Debug, Default)]
pub struct ParityReport {
    pub checks: Vec<Check>,
}

impl ParityReport {
    pub fn push(&mut self, c: Check) {
        self.checks.push(c);
    }

    /// Every comparison passed, and at least one comparison ran (skips alone are a failure).
    pub fn all_ok(&self) -> bool {
        self.compared() > 0 && self.checks.iter().all(Check::ok)
    }

    /// The checks that compared something (not skipped).
    pub fn compared(&self) -> usize {
        self.checks.iter().filter(|c| !c.skipped()).count()
    }

    pub fn skipped(&self) -> Vec<&Check> {
        self.checks.iter().filter(|c| c.skipped()).collect()
    }

    /// The checks out of tolerance; with nothing compared at all, the report itself fails.
    pub fn failures(&self) -> Vec<&Check> {
        self.checks.iter().filter(|c| !c.ok()).collect()
    }

    /// Why the run fails, if it does: the failed checks, or that nothing could be compared.
    pub fn problems(&self) -> Vec<String> {
        let mut v: Vec<String> = self.failures().iter().map(|c| c.to_string()).collect();
        if self.compared() == 0 {
            v.push("nothing could be compared: the fixture holds none of the tensors the checks need".into());
        }
        v
    }

    pub fn table(&self) -> String {
        let mut s = String::new();
        for c in &self.checks {
            s.push_str(&c.to_string());
            s.push('\n');
        }
        let failed = self.failures().len();
        s.push_str(&format!("{} checks, {} failed, {} not in fixture\n", self.compared(), failed, self.skipped().len()));
        s
    }
}
