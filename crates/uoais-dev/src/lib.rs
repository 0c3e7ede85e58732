//! Developer tools of uoais-rs, kept out of the library's public face: the parity harness
//! against golden fixtures of the official implementation ([`parity`]), golden-fixture access
//! ([`fixture`]), the benchmarks behind `uoais bench` ([`bench`](mod@bench)), the metric-case runner
//! ([`metric_cases`]), state-dict listings ([`listing`]), the weight recipe of the full-width
//! fixtures ([`recipe`]), the f64 gradient check ([`gradcheck`]) and a loopback HTTP client for
//! the service's tests and benchmark ([`http`]). Used by the CLI and the tests.

pub mod bench;
pub mod fixture;
pub mod gradcheck;
pub mod http;
pub mod listing;
pub mod metric_cases;
pub mod parity;
pub mod recipe;
