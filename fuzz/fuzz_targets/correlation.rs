//! The band correlation, its pyramid, lookup and backward passes on odd sizes and arbitrary values.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../../crates/dualexpo-core/tests/fuzz_bodies/correlation.rs"]
mod body;

fuzz_target!(|data: &[u8]| body::run(data));
