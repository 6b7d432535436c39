//! Histogram metrics on arbitrary sizes, channels, bit depths, strides, regions and pixels.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "../../crates/dualexpo-core/tests/fuzz_bodies/metrics.rs"]
mod body;

fuzz_target!(|data: &[u8]| {
    body::run(data); // whether it reached the assertions: counted by tests/fuzz_replay.rs
});
