//! Helpers shared by the integration tests (each test crate uses a part of them).
#![allow(dead_code)]

pub mod cli;
pub mod mutants;
pub mod schema;
pub mod train;
