//! Small shared helpers: stage tracing for parity checks, stage timing, atomic writes, a pixel
//! font for plots.

pub mod atomic;
pub mod pixel_font;
pub mod timing;
pub mod trace;
