//! Image formation with arbitrary camera parameters, exposures and radiance (NaN, inf, negative).
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../../crates/dualexpo-core/tests/fuzz_bodies/formation.rs"]
mod body;

fuzz_target!(|data: &[u8]| {
    body::run(data); // whether it reached the assertions: counted by tests/fuzz_replay.rs
});
