//! The cargo-fuzz targets' bodies (tests/fuzz_bodies/, shared with fuzz/fuzz_targets/) replayed on
//! seeded inputs, so that CI runs them on stable Rust without libFuzzer: each input is 0-600 bytes
//! whose 8-byte words are, half of the time, a float a boundary likes (NaN, +-inf, 0, -0, subnormal,
//! f64::MAX, the camera defaults...) and otherwise random. Each body asserts its own invariants and
//! must not panic. `FUZZ_CASES` sets the inputs per target (default 25 000).
#![allow(clippy::unwrap_used)]

#[path = "fuzz_bodies/adec.rs"]
mod adec;
#[path = "fuzz_bodies/correlation.rs"]
mod correlation;
#[path = "fuzz_bodies/formation.rs"]
mod formation;
#[path = "fuzz_bodies/metrics.rs"]
mod metrics;

const SPECIAL: [f64; 18] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MIN_POSITIVE,
    5e-324,
    f64::MAX,
    f64::MIN,
    1e300,
    1e-300,
    5e-3,
    1.0 / 30.0,
    64.0,
    1e39,
];

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

fn inputs(seed: u64) -> impl Iterator<Item = Vec<u8>> {
    let n: usize = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(25_000);
    let mut rng = SplitMix(seed);
    (0..n).map(move |_| {
        let len = (rng.next() % 601) as usize;
        let mut d = Vec::with_capacity(len + 8);
        while d.len() < len {
            let r = rng.next();
            let word = if r & 1 == 0 {
                SPECIAL[(r >> 1) as usize % SPECIAL.len()].to_le_bytes()
            } else {
                rng.next().to_le_bytes()
            };
            d.extend_from_slice(&word);
        }
        d.truncate(len);
        d
    })
}

#[test]
fn adec_body_on_seeded_inputs() {
    inputs(1).for_each(|d| adec::run(&d));
}

#[test]
fn correlation_body_on_seeded_inputs() {
    inputs(2).for_each(|d| correlation::run(&d));
}

#[test]
fn formation_body_on_seeded_inputs() {
    inputs(3).for_each(|d| formation::run(&d));
}

#[test]
fn metrics_body_on_seeded_inputs() {
    inputs(4).for_each(|d| metrics::run(&d));
}
