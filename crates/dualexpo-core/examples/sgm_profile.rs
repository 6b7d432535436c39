#![allow(clippy::unwrap_used)]
use dualexpo_core::sgm::{self, aggregate, census, select, Exposure, FusedCosts, Kernel, Params};
use ndarray::Array2;
use std::time::Instant;
fn main() {
    let (h, w, d) = (384, 640, 128);
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let tex = Array2::from_shape_simple_fn((h, w + 128), || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 56) as u32
    });
    let tex = census::box_sum(tex.view(), 1).unwrap();
    let l = Array2::from_shape_fn((h, w), |(y, x)| tex[(y, x + 100)]);
    let r = Array2::from_shape_fn((h, w), |(y, x)| {
        tex[(y, (x + 100 + 96 * x / w).min(w + 127))]
    });
    let win = census::Window::new(9, 7).unwrap();
    let t = Instant::now();
    let (cl, cr) = (
        census::census(l.view(), win).unwrap(),
        census::census(r.view(), win).unwrap(),
    );
    println!("census x2 {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let ex = [Exposure {
        left: cl.view(),
        right: cr.view(),
        weight: None,
    }];
    let p = Params {
        disparities: d,
        ..Params::default()
    };
    let costs = FusedCosts::new(&ex, win.bits(), d, Kernel::Auto).unwrap();
    let mut buf = vec![0u8; w * d];
    for _ in 0..3 {
        let t = Instant::now();
        for y in 0..h {
            costs.row(y, 0, w, &mut buf);
        }
        println!("costs (1 thread) {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let sv = aggregate::aggregate(&costs, None, &p).unwrap();
        println!("aggregate {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let m = select::select(&sv, h, w, &p).unwrap();
        println!(
            "select {:.1} ms  {}",
            t.elapsed().as_secs_f64() * 1e3,
            m.disparity[(0, 0)]
        );
        let t = Instant::now();
        let _ = sgm::match_exposures(&ex, win.bits(), None, &p).unwrap();
        println!("all {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        let mut b = aggregate::Buffers::default();
        for _ in 0..(if std::env::var("MANY").is_ok() { 40 } else { 4 }) {
            let t = Instant::now();
            let c2 = FusedCosts::new(&ex, win.bits(), d, Kernel::Auto).unwrap();
            let _ = aggregate::aggregate_and_select(&mut b, &c2, None, &p).unwrap();
            println!("reused {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        }
    }
}
