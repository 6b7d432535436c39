//! One ADEC step on arbitrary exposures, metrics and parameters (NaN, inf and huge values included).
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../../crates/dualexpo-core/tests/fuzz_bodies/adec.rs"]
mod body;

fuzz_target!(|data: &[u8]| {
    body::run(data); // whether it reached the assertions: counted by tests/fuzz_replay.rs
});
