//! Developer tools of uoais-rs, kept out of the library's public face: the parity harness
//! against golden fixtures of the official implementation ([`parity`]), golden-fixture access
//! ([`fixture`]), the benchmarks behind `uoais bench` ([`bench`](mod@bench)), the metric-case runner
//! ([`metric_cases`]), state-dict listings ([`listing`]), the weight recipe of the full-width
//! fixtures ([`recipe`]), the f64 gradient checks (module by module: [`gradcheck`]; the whole training loss:
//! [`gradcheck_loss`]), the f32-versus-exact gradient spread ([`precision_spread`]) and a loopback HTTP client for
//! the service's tests and benchmark ([`http`]). Used by the CLI and the tests.

pub mod bench;
pub mod fixture;
pub mod gradcheck;
pub mod gradcheck_loss;
pub mod precision_spread;
pub mod http;
pub mod listing;
pub mod metric_cases;
pub mod parity;
pub mod recipe;
