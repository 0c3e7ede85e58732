//! The golden metric cases (`tests/fixtures/metrics` layout): reading a case, scoring it with the
//! library's evaluation, comparing with the official numbers, and exporting cases as an
//! OSD-layout dataset for end-to-end checks.

pub mod cases;
pub mod compare;
pub mod osd_export;
