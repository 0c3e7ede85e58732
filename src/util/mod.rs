//! Small shared helpers: stage tracing for parity checks, golden-fixture access, atomic writes.

pub mod atomic;
pub mod fixture;
pub mod pixel_font;
pub mod timing;
pub mod trace;
