//! The band correlation, its pyramid, lookup and backward passes on odd sizes and arbitrary values.
//! The body of the cargo-fuzz target of the same name (fuzz/fuzz_targets/), also replayed on
//! seeded inputs by tests/fuzz_replay.rs, so that CI runs it on stable Rust.
use dualexpo_core::correlation::{
    lookup, lookup_backward, lookup_backward_nhwc, lookup_nhwc, pool_pairs, volume,
    volume_backward, volume_backward_nchw, volume_nchw, Dims,
};

pub fn run(data: &[u8]) {
    if data.len() < 6 {
        return;
    }
    let d = Dims {
        b: (data[0] % 3) as usize,
        h: (data[1] % 5) as usize,
        w: (data[2] % 19) as usize,
        c: (data[3] % 10) as usize,
    };
    let max_disp = (data[4] % 24) as usize;
    let radius = (data[5] % 5) as usize;
    let px = &data[6..];
    let val = |i: usize| {
        if px.len() < 4 {
            0.25
        } else {
            f32::from_le_bytes([
                px[i % px.len()],
                px[(i + 1) % px.len()],
                px[(i + 2) % px.len()],
                px[(i + 3) % px.len()],
            ])
        }
    };
    let f1: Vec<f32> = (0..d.len()).map(|i| val(4 * i)).collect();
    let f2: Vec<f32> = (0..d.len()).map(|i| val(4 * i + 2)).collect();
    let Ok(v) = volume(&f1, &f2, d, max_disp) else {
        return;
    };
    let n = d.b * d.h * d.w;
    assert_eq!(v.len(), n * max_disp);
    let g = vec![1.0f32; v.len()];
    let (g1, g2) = volume_backward(&f1, &f2, &g, d, max_disp).expect("backward of a valid volume");
    assert_eq!((g1.len(), g2.len()), (f1.len(), f2.len()));
    // The channels-first entry points on the same values (read as (B, C, H, W)).
    assert_eq!(
        volume_nchw(&f1, &f2, d, max_disp)
            .expect("channels-first volume")
            .len(),
        v.len()
    );
    let (h1, h2) =
        volume_backward_nchw(&f1, &f2, &g, d, max_disp).expect("channels-first backward");
    assert_eq!((h1.len(), h2.len()), (f1.len(), f2.len()));
    let disp: Vec<f32> = (0..n).map(|i| val(4 * i + 1)).collect();
    if let Ok(out) = lookup(&[(&v[..], max_disp)], &disp, d.b, d.h, d.w, radius) {
        let gv = lookup_backward(
            &out,
            max_disp,
            &disp,
            d.b,
            d.h,
            d.w,
            0,
            radius,
            2 * radius + 1,
            0,
        )
        .expect("lookup backward");
        assert_eq!(gv.len(), v.len());
        let nhwc = lookup_nhwc(&[(&v[..], max_disp)], &disp, d.b, d.h, d.w, radius)
            .expect("channels-last lookup");
        assert_eq!(nhwc.len(), out.len());
        let gn = lookup_backward_nhwc(
            &nhwc,
            max_disp,
            &disp,
            d.b,
            d.h,
            d.w,
            0,
            radius,
            2 * radius + 1,
            0,
        )
        .expect("backward");
        assert_eq!(gn.len(), v.len());
    }
    if max_disp >= 2 {
        assert_eq!(
            pool_pairs(&v, n, max_disp).map(|p| p.len()).unwrap_or(0),
            n * (max_disp / 2)
        );
    }
}
