//! Image formation with arbitrary camera parameters, exposures and radiance (NaN, inf, negative).
//! The body of the cargo-fuzz target of the same name (fuzz/fuzz_targets/), also replayed on
//! seeded inputs by tests/fuzz_replay.rs, so that CI runs it on stable Rust.
use dualexpo_core::formation::{capture, capture_many, CameraModel, Noise, Recipe};

/// Returns whether `data` reached the assertions with its own camera (not the default one it falls
/// back to when the decoded camera is invalid).
pub fn run(data: &[u8]) -> bool {
    if data.len() < 8 * 9 + 4 {
        return false;
    }
    let f: Vec<f64> = data
        .chunks_exact(8)
        .take(9)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
        .collect();
    let rest = &data[72..];
    let cam = CameraModel {
        recipe: if rest[0] & 1 == 0 {
            Recipe::Physical
        } else {
            Recipe::Paper
        },
        bits: (rest[1] % 18) as u32,
        exposure_ref_s: f[0],
        shutter_min_s: f[1],
        shutter_max_s: f[2],
        gain_max: f[3],
        sigma_pre: f[4],
        sigma_post: f[5],
        shot_noise: rest[2] & 1 == 1,
        full_well_e: f[6],
        electrons_per_unit: 2000.0,
        black_level: 0.0,
        dr_range: f[7],
    };
    let own = cam.validate().is_ok();
    let cam = if own { cam } else { CameraModel::physical() };
    let px = &rest[4..];
    let (h, w) = ((rest[3] % 9) as usize, (rest[3] / 9 % 9) as usize);
    let r = ndarray::ArrayD::from_shape_fn(ndarray::IxDyn(&[h, w, 3]), |i| {
        let k = 4 * ((i[0] * w + i[1]) * 3 + i[2]);
        if px.len() < 4 {
            0.5
        } else {
            f32::from_le_bytes([
                px[k % px.len()],
                px[(k + 1) % px.len()],
                px[(k + 2) % px.len()],
                px[(k + 3) % px.len()],
            ])
        }
    });
    let k = cam.max_level() as u32;
    if cam.bits <= 8 {
        if let Ok((img, split)) = capture::<u8>(
            &r.view(),
            f[8],
            &cam,
            Noise::Seeded {
                seed: f[8].to_bits(),
                view: 0,
            },
        ) {
            assert!(
                img.iter().all(|&v| (v as u32) <= k) && split.gain >= 1.0 && split.shutter_s > 0.0
            );
            return own;
        }
    } else if let Ok((imgs, _)) = capture_many::<u16>(
        &[&r.view(), &r.view()],
        f[8],
        &cam,
        &[Noise::Off, Noise::Seeded { seed: 1, view: 1 }],
    ) {
        assert!(imgs.iter().all(|a| a.iter().all(|&v| (v as u32) <= k)));
        return own;
    }
    false
}
