//! Matching costs: the Hamming distance of census codes per exposure, fused with the paper's weights
//! (Eq. 11 applied to costs): C(p, d) = sum_i W_i(p) H_i(p, d) / (sum_i W_i(p) + eps), in u8 at
//! `COST_SCALE` units per bit. A disparity whose match would lie outside the right image (d > x)
//! costs half a code's bits, what two unrelated codes differ by: neither evidence for it nor
//! against it, so that the paths carry the disparity of the pixels beside it into the left border
//! (the maximum cost would rule out the border's true, large disparities).

use super::{Kernel, COST_SCALE};
use crate::error::{alloc, Error, Result};
use ndarray::ArrayView2;

/// The paper's epsilon of Eq. 11 (the torch fusion's too).
pub const EPS: f32 = 1e-6;
/// Fixed-point unit of a weight's share: shares of one pixel sum to about 2^10.
const SHARE_BITS: u32 = 10;

/// One exposure's census codes, left and right view, on frame 1's grid, and its weight map (None:
/// W = 1 everywhere, the paper's "no weighted fusion" ablation).
#[derive(Clone, Copy, Debug)]
pub struct Exposure<'a> {
    pub left: ArrayView2<'a, u64>,
    pub right: ArrayView2<'a, u64>,
    pub weight: Option<ArrayView2<'a, f32>>,
}

/// The fused cost of any row, computed on demand from the codes (a row costs W x D bytes).
pub struct FusedCosts {
    h: usize,
    w: usize,
    d: usize,
    /// Each exposure's left codes, row-major.
    left: Vec<Vec<u64>>,
    /// Each exposure's right codes with every row reversed: rev[y][w - 1 - x] = right[y][x], so
    /// that the codes x, x - 1, ..., x - d + 1 of one pixel's candidates are contiguous.
    right_rev: Vec<Vec<u64>>,
    /// Each exposure's share of each pixel, in 2^-10 (None: one exposure, share 1).
    share: Option<Vec<Vec<u16>>>,
    no_match: u8,
    pub(super) kernel: Kernel,
}

impl FusedCosts {
    /// Checks and prepares the exposures: codes of one size, `bits` per code (the census window's,
    /// at most 63), weights finite and >= 0.
    pub fn new(
        exposures: &[Exposure<'_>],
        bits: u32,
        disparities: usize,
        kernel: Kernel,
    ) -> Result<FusedCosts> {
        let first = exposures
            .first()
            .ok_or_else(|| Error::value("exposures", "at least one exposure", 0))?;
        if exposures.len() > 8 {
            return Err(Error::value(
                "exposures",
                "at most 8 exposures",
                exposures.len(),
            ));
        }
        if bits == 0 || bits > 63 {
            return Err(Error::value("bits", "census bits in [1, 63]", bits));
        }
        let (h, w) = first.left.dim();
        if h == 0 || w == 0 {
            return Err(Error::shape(
                "left",
                "a non-empty image",
                format!("{h}x{w}"),
            ));
        }
        let mut left = Vec::with_capacity(exposures.len());
        let mut right_rev = Vec::with_capacity(exposures.len());
        for (i, e) in exposures.iter().enumerate() {
            let name = |v: &str| {
                if i == 0 {
                    format!("{v}1")
                } else {
                    format!("{v}{}", i + 1)
                }
            };
            for (arg, a) in [(name("left"), &e.left), (name("right"), &e.right)] {
                if a.dim() != (h, w) {
                    return Err(Error::shape(
                        &arg,
                        format!("left1's size ({h}, {w})"),
                        format!("{:?}", a.dim()),
                    ));
                }
            }
            let mut l = alloc("left", &[h, w], 0u64)?;
            for (o, &v) in l.iter_mut().zip(e.left.iter()) {
                *o = v;
            }
            let mut r = alloc("right", &[h, w], 0u64)?;
            for (y, row) in e.right.rows().into_iter().enumerate() {
                for (x, &v) in row.iter().enumerate() {
                    r[y * w + w - 1 - x] = v;
                }
            }
            left.push(l);
            right_rev.push(r);
        }
        let weighted = exposures.len() > 1 || first.weight.is_some();
        let share = if weighted {
            Some(shares(exposures, h, w)?)
        } else {
            None
        };
        Ok(FusedCosts {
            h,
            w,
            d: disparities,
            left,
            right_rev,
            share,
            no_match: (COST_SCALE as u32 * bits / 2) as u8,
            kernel,
        })
    }

    pub fn dim(&self) -> (usize, usize) {
        (self.h, self.w)
    }

    pub fn disparities(&self) -> usize {
        self.d
    }

    /// The fused costs of pixels x0..x1 of row y, D per pixel, into `out`.
    pub fn row(&self, y: usize, x0: usize, x1: usize, out: &mut [u8]) {
        match self.kernel {
            Kernel::Auto => row_fast(self, y, x0, x1, out),
            Kernel::Portable => row_body(self, y, x0, x1, out),
        }
    }
}

/// Each exposure's share W_i / (sum_j W_j + eps) of each pixel, rounded to 2^-10.
fn shares(exposures: &[Exposure<'_>], h: usize, w: usize) -> Result<Vec<Vec<u16>>> {
    let n = exposures.len();
    let mut ws: Vec<Vec<f32>> = Vec::with_capacity(n);
    for (i, e) in exposures.iter().enumerate() {
        let arg = format!("weight{}", i + 1);
        let v = match &e.weight {
            None => vec![1.0f32; h * w],
            Some(a) => {
                if a.dim() != (h, w) {
                    return Err(Error::shape(
                        &arg,
                        format!("left1's size ({h}, {w})"),
                        format!("{:?}", a.dim()),
                    ));
                }
                let v: Vec<f32> = a.iter().copied().collect();
                if let Some(bad) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                    return Err(Error::value(&arg, "finite weights >= 0", bad));
                }
                v
            }
        };
        ws.push(v);
    }
    let mut out = vec![alloc("weight", &[h, w], 0u16)?; n];
    for p in 0..h * w {
        let total: f32 = ws.iter().map(|v| v[p]).sum::<f32>() + EPS;
        for i in 0..n {
            out[i][p] = ((ws[i][p] / total) * (1u32 << SHARE_BITS) as f32).round() as u16;
        }
    }
    Ok(out)
}

#[multiversion::multiversion(targets(
    "x86_64+avx2+avx+popcnt+bmi1+bmi2+lzcnt",
    "x86_64+sse4.2+popcnt"
))]
fn row_fast(c: &FusedCosts, y: usize, x0: usize, x1: usize, out: &mut [u8]) {
    row_body(c, y, x0, x1, out)
}

#[inline(always)]
fn row_body(c: &FusedCosts, y: usize, x0: usize, x1: usize, out: &mut [u8]) {
    let (w, d) = (c.w, c.d);
    let base = y * w;
    let mut acc = [0u32; 64];
    for (x, cell) in (x0..x1).zip(out.chunks_exact_mut(d)) {
        let reach = d.min(x + 1);
        let j0 = base + w - 1 - x;
        match &c.share {
            None => {
                let l = c.left[0][base + x];
                let rr = &c.right_rev[0][j0..j0 + reach];
                for (o, &r) in cell[..reach].iter_mut().zip(rr) {
                    *o = (COST_SCALE as u32 * (l ^ r).count_ones()) as u8;
                }
            }
            Some(share) => {
                // In blocks of 64 disparities: shares x bits sum in u32, then round to u8.
                for k0 in (0..reach).step_by(64) {
                    let k1 = (k0 + 64).min(reach);
                    let acc = &mut acc[..k1 - k0];
                    acc.fill(0);
                    for (i, sh) in share.iter().enumerate() {
                        let f = sh[base + x] as u32;
                        let l = c.left[i][base + x];
                        let rr = &c.right_rev[i][j0 + k0..j0 + k1];
                        for (a, &r) in acc.iter_mut().zip(rr) {
                            *a += f * (l ^ r).count_ones();
                        }
                    }
                    let half = 1u32 << (SHARE_BITS - 1);
                    for (o, &a) in cell[k0..k1].iter_mut().zip(acc.iter()) {
                        *o = ((a * COST_SCALE as u32 + half) >> SHARE_BITS).min(255) as u8;
                    }
                }
            }
        }
        cell[reach..].fill(c.no_match);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests fail loudly by design
mod tests {
    use super::*;
    use ndarray::array;

    fn one_row(c: &FusedCosts, y: usize) -> Vec<u8> {
        let (_, w) = c.dim();
        let mut out = vec![0u8; w * c.disparities()];
        c.row(y, 0, w, &mut out);
        out
    }

    #[test]
    fn hamming_costs_by_hand() {
        // Left codes 0b1011, 0b0001; right 0b1000, 0b0111 (4-bit codes, as a 5-pixel window's).
        let l = array![[0b1011u64, 0b0001]];
        let r = array![[0b1000u64, 0b0111]];
        let e = Exposure {
            left: l.view(),
            right: r.view(),
            weight: None,
        };
        let c = FusedCosts::new(&[e], 4, 2, Kernel::Auto).unwrap();
        // x=0: d=0 popcount(1011^1000)=2 -> 8, d=1 leaves the image -> 4*4/2=8.
        // x=1: d=0 popcount(0001^0111)=2 -> 8, d=1 popcount(0001^1000)=2 -> 8.
        assert_eq!(one_row(&c, 0), vec![8, 8, 8, 8]);
        let c = FusedCosts::new(&[e], 6, 2, Kernel::Auto).unwrap();
        assert_eq!(one_row(&c, 0)[1], 12);
    }

    #[test]
    fn fused_costs_by_hand() {
        // Two exposures, one pixel pair: H1 = 3, H2 = 1 at d = 0, weights 0.75 and 0.25:
        // C = 4 (0.75 * 3 + 0.25 * 1) = 10; with W = 1 both: 4 * 2 = 8; with W1 = 0: 4.
        let (l1, r1) = (array![[0b111u64]], array![[0u64]]);
        let (l2, r2) = (array![[0b100u64]], array![[0u64]]);
        let cost = |w1: f32, w2: f32| {
            let (a, b) = (array![[w1]], array![[w2]]);
            let es = [
                Exposure {
                    left: l1.view(),
                    right: r1.view(),
                    weight: Some(a.view()),
                },
                Exposure {
                    left: l2.view(),
                    right: r2.view(),
                    weight: Some(b.view()),
                },
            ];
            one_row(&FusedCosts::new(&es, 8, 1, Kernel::Auto).unwrap(), 0)[0]
        };
        assert_eq!(cost(0.75, 0.25), 10);
        assert_eq!(cost(1.0, 1.0), 8);
        assert_eq!(cost(0.0, 0.3), 4);
        // Both weights 0 (the eps of Eq. 11): no evidence, cost 0.
        assert_eq!(cost(0.0, 0.0), 0);
    }

    #[test]
    fn bad_exposures_are_named() {
        let a = array![[1u64, 2]];
        let b = array![[1u64]];
        let e = Exposure {
            left: a.view(),
            right: b.view(),
            weight: None,
        };
        assert_eq!(
            FusedCosts::new(&[e], 8, 4, Kernel::Auto)
                .err()
                .unwrap()
                .arg(),
            "right1"
        );
        let wn = array![[f32::NAN, 1.0]];
        let e = Exposure {
            left: a.view(),
            right: a.view(),
            weight: Some(wn.view()),
        };
        assert_eq!(
            FusedCosts::new(&[e], 8, 4, Kernel::Auto)
                .err()
                .unwrap()
                .arg(),
            "weight1"
        );
        assert_eq!(
            FusedCosts::new(&[], 8, 4, Kernel::Auto)
                .err()
                .unwrap()
                .arg(),
            "exposures"
        );
    }
}
