//! One ADEC step on arbitrary exposures, metrics and parameters (NaN, inf and huge values included).
//! The body of the cargo-fuzz target of the same name (fuzz/fuzz_targets/), also replayed on
//! seeded inputs by tests/fuzz_replay.rs, so that CI runs it on stable Rust.
use dualexpo_core::control::{adec_step, AdecParams, Domain, EvBounds, Metrics};

/// Returns whether `data` reached the assertions (the step was accepted).
pub fn run(data: &[u8]) -> bool {
    if data.len() < 8 * 13 {
        return false;
    }
    let f: Vec<f64> = data
        .chunks_exact(8)
        .take(13)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
        .collect();
    let m = |i: usize| Metrics {
        skewness: f[i],
        low_ratio: f[i + 1],
        high_ratio: f[i + 2],
        mean: 0.5,
        n: 1,
    };
    let p = AdecParams {
        alpha: f[8],
        tau_h: f[9],
        gap: f[10],
        bounds: EvBounds {
            min: f[11],
            max: f[12],
        },
        // The lowest bit of e1 picks the domain (both must give finite, in-bounds exposures).
        domain: if f[0].to_bits() & 1 == 1 {
            Domain::Linear
        } else {
            Domain::Ev
        },
    };
    if let Ok(s) = adec_step(f[0], f[1], &m(2), &m(5), &p) {
        assert!(s.e1.is_finite() && s.e2.is_finite());
        assert!(
            s.e1 >= p.bounds.min
                && s.e1 <= p.bounds.max
                && s.e2 >= p.bounds.min
                && s.e2 <= p.bounds.max
        );
        return true;
    }
    false
}
