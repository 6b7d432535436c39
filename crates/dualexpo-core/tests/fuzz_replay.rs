//! The cargo-fuzz targets' bodies (tests/fuzz_bodies/, shared with fuzz/fuzz_targets/) replayed on
//! seeded inputs, so that CI runs them on stable Rust without libFuzzer. Every other input is 0-600
//! bytes whose 8-byte words are, half of the time, a float a boundary likes (NaN, +-inf, 0, -0,
//! subnormal, f64::MAX, the camera defaults...) and otherwise random; the inputs between are drawn so
//! that they decode to valid arguments (one word in eight of them replaced by such a float), because
//! the bodies assert their invariants only on what the core accepts. Each body returns whether an
//! input reached its assertions (the formation body: with the input's own camera, not its default
//! fallback); each test counts those and asserts a minimum share, and that one hand-made valid input
//! reaches them. Each body must not panic. `FUZZ_CASES` sets the inputs per target (default 25 000).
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

/// The least share of a target's inputs that must reach its body's assertions.
const LEAST_REACHED: f64 = 0.3;

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// Uniform in lo..hi (integers, hi exclusive).
    fn below(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
}

fn words(f: &[f64]) -> Vec<u8> {
    f.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// One valid input in eight gets one of its floats replaced by a boundary value.
fn near_valid(rng: &mut SplitMix, f: &mut [f64]) {
    if rng.next() % 8 == 0 {
        let i = rng.next() as usize % f.len();
        f[i] = SPECIAL[rng.next() as usize % SPECIAL.len()];
    }
}

/// Boundary-word inputs (even positions) and `valid(rng)` (odd positions).
fn inputs(seed: u64, valid: fn(&mut SplitMix) -> Vec<u8>) -> impl Iterator<Item = Vec<u8>> {
    let n: usize = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(25_000);
    let mut rng = SplitMix(seed);
    (0..n).map(move |i| {
        if i % 2 == 1 {
            return valid(&mut rng);
        }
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

/// Runs `body` on every input of `seed` and asserts that at least `LEAST_REACHED` of them reached its
/// assertions (as the body returns).
fn replay(what: &str, seed: u64, valid: fn(&mut SplitMix) -> Vec<u8>, body: fn(&[u8]) -> bool) {
    let (mut n, mut reached) = (0usize, 0usize);
    for d in inputs(seed, valid) {
        reached += body(&d) as usize;
        n += 1;
    }
    eprintln!("{what}: {reached} of {n} inputs reached the body's assertions");
    assert!(
        n > 0 && reached as f64 >= LEAST_REACHED * n as f64,
        "{what}: {reached} of {n} inputs reached the body's assertions (at least {LEAST_REACHED})"
    );
}

// --- ADEC ---------------------------------------------------------------------------------------

/// 13 floats as the ADEC body reads them: e1, e2 (around the bounds), S, L, H twice, alpha, tau_h,
/// gap, ev_min, ev_max.
fn adec_valid(r: &mut SplitMix) -> Vec<u8> {
    let lo = r.uniform(-12.0, 4.0);
    let hi = lo + r.uniform(0.1, 20.0);
    let mut f = vec![r.uniform(lo - 1.0, hi + 1.0), r.uniform(lo - 1.0, hi + 1.0)];
    for _ in 0..2 {
        f.extend([
            r.uniform(-1.0, 1.0),
            r.uniform(0.0, 1.0),
            r.uniform(0.0, 1.0),
        ]);
    }
    f.extend([
        r.uniform(0.0, 3.0),
        r.uniform(0.0, 1.0),
        r.uniform(0.0, 6.0),
        lo,
        hi,
    ]);
    near_valid(r, &mut f);
    words(&f)
}

#[test]
fn adec_body_on_seeded_inputs() {
    let known = words(&[
        1.0, 0.0, 0.0, 0.2, 0.1, 0.0, 0.06, 0.3, 0.5, 0.05, 2.5, -10.0, 10.0,
    ]);
    assert!(adec::run(&known));
    replay("adec", 1, adec_valid, adec::run);
}

// --- correlation --------------------------------------------------------------------------------

fn correlation_valid(r: &mut SplitMix) -> Vec<u8> {
    let mut d: Vec<u8> = (0..6).map(|_| r.next() as u8).collect();
    d.extend((0..r.below(4, 600)).map(|_| r.next() as u8));
    d
}

#[test]
fn correlation_body_on_seeded_inputs() {
    inputs(2, correlation_valid).for_each(|d| correlation::run(&d));
}

// --- formation ----------------------------------------------------------------------------------

/// A valid camera as the formation body reads it (9 floats: reference exposure, shutter bounds, gain,
/// noise, full well, DR range, the exposure; then recipe, bits 1-16, shot noise, size) and finite
/// non-negative radiance, one float per pixel and channel.
fn formation_valid(r: &mut SplitMix) -> Vec<u8> {
    let tmin = r.uniform(1e-6, 1e-3);
    let mut f = vec![
        r.uniform(1e-4, 1.0),
        tmin,
        r.uniform(tmin, 1.0),
        r.uniform(1.0, 1e3),
        r.uniform(0.0, 5.0),
        r.uniform(0.0, 5.0),
        r.uniform(1e2, 1e5),
        r.uniform(1.5, 20.0),
        r.uniform(-12.0, 12.0),
    ];
    near_valid(r, &mut f);
    let mut d = words(&f);
    let (h, w) = (r.below(1, 9), r.below(1, 9));
    d.extend([
        r.next() as u8,
        r.below(1, 17) as u8,
        r.next() as u8,
        (h + 9 * w) as u8,
    ]);
    for _ in 0..h * w * 3 {
        d.extend((r.uniform(0.0, 1e3) as f32).to_le_bytes());
    }
    d
}

#[test]
fn formation_body_on_seeded_inputs() {
    // A 4-bit physical camera, 1x1 px, EV 0, radiance 0.5.
    let mut known = words(&[5e-3, 1e-5, 1.0 / 30.0, 64.0, 3.0, 2.0, 1e4, 8.0, 0.0]);
    known.extend([0, 4, 1, 1 + 9]);
    known.extend(0.5f32.to_le_bytes());
    assert!(formation::run(&known));
    replay(
        "formation with the fuzzed camera",
        3,
        formation_valid,
        formation::run,
    );
}

// --- metrics ------------------------------------------------------------------------------------

/// The metrics body's 12 bytes of a valid configuration (sides 1-40, the pixel type's bits, stride
/// 1-5, a region inside the image or none, thresholds low < high) and pixels around one level, so
/// that the skewness spans [-1, 1].
fn metrics_valid(r: &mut SplitMix) -> Vec<u8> {
    let (h, w) = (r.below(1, 41), r.below(1, 41));
    let mut d = vec![
        h as u8,
        w as u8,
        r.below(0, 2) as u8, // gray or RGB (2 channels is an image the body's core refuses)
        0x80,
        r.below(1, 6) as u8,
        0,
        0,
        0,
        0,
        0,
    ];
    if h >= 2 && w >= 2 && r.next() % 2 == 0 {
        let (y, x) = (r.below(0, (h - 1).min(9)), r.below(0, (w - 1).min(9)));
        d[5] = 1;
        d[6] = y as u8;
        d[7] = x as u8;
        d[8] = r.below(1, (h - y).min(39) + 1) as u8;
        d[9] = r.below(1, (w - x).min(39) + 1) as u8;
    }
    let low = r.below(0, 200);
    d.extend([low as u8, r.below(low + 1, 201) as u8]);
    let (level, spread) = (r.below(0, 256) as i64, r.below(1, 96) as i64);
    for _ in 0..2 * h * w * 3 {
        d.push((level + r.below(0, 2 * spread as u64) as i64 - spread).clamp(0, 255) as u8);
    }
    d
}

#[test]
fn metrics_body_on_seeded_inputs() {
    // A 2x2 gray image of levels 0, 0, 255, 255, default bits, stride 1, no region, thresholds 0.05, 0.95.
    let mut known = vec![2, 2, 0, 0x80, 1, 0, 0, 0, 0, 0, 10, 190];
    known.extend([0, 0, 255, 255]);
    assert!(metrics::run(&known));
    replay("metrics", 4, metrics_valid, metrics::run);
}
