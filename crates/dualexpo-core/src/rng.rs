//! Counter-based noise: the standard normals of element block b of stream (seed, view) come from a
//! generator seeded by (seed, view, b) alone, so a capture is the same for any thread count.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Elements per block (one generator each).
pub const BLOCK: usize = 4096;

fn mix(mut z: u64) -> u64 {
    // SplitMix64 finaliser.
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The generator of block `block` of stream (`seed`, `view`).
pub fn block_rng(seed: u64, view: u64, block: u64) -> Xoshiro256PlusPlus {
    let key = mix(mix(seed ^ 0x9e37_79b9_7f4a_7c15)
        .wrapping_add(view.wrapping_mul(0xd1b5_4a32_d192_ed03))
        ^ block);
    Xoshiro256PlusPlus::seed_from_u64(key)
}

/// Fills `out` (elements `first..first + out.len()` of a block-aligned stream) with N(0, 1) draws.
pub fn fill_block(out: &mut [f32], seed: u64, view: u64, block: u64) {
    let mut rng = block_rng(seed, view, block);
    for v in out.iter_mut() {
        *v = StandardNormal.sample(&mut rng);
    }
}

/// The standard normals of stream (`seed`, `view`) for `n` elements.
pub fn standard_normal(n: usize, seed: u64, view: u64) -> crate::Result<Vec<f32>> {
    use rayon::prelude::*;
    let mut out = crate::alloc("shape", &[n], 0f32)?;
    out.par_chunks_mut(BLOCK)
        .enumerate()
        .for_each(|(b, chunk)| fill_block(chunk, seed, view, b as u64));
    Ok(out)
}
