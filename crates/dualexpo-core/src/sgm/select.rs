//! Disparity selection from the aggregated costs S: winner takes all (Hirschmueller, PAMI 2008, Eq.
//! 14), sub-pixel refinement, the uniqueness test, the left-right check against the right view's
//! winners read from the same S (d_R(x_r) = argmin_d S(x_r + d, d)), and hole filling.

use super::{Kernel, Params, Subpixel};
use crate::error::{Error, Result};
use ndarray::{Array2, ArrayView2};

/// One pixel's selection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Selected {
    pub disparity: f32,
    pub valid: bool,
    pub confidence: f32,
}

/// The sub-pixel offset of the winner from the costs either side (a, c) and its own (b <= a, c).
#[inline]
pub fn subpixel_offset(mode: Subpixel, a: u16, b: u16, c: u16) -> f32 {
    let (a, b, c) = (a as f32, b as f32, c as f32);
    match mode {
        Subpixel::None => 0.0,
        Subpixel::Parabola => {
            let den = a + c - 2.0 * b;
            if den > 0.0 {
                (a - c) / (2.0 * den)
            } else {
                0.0
            }
        }
        Subpixel::Equiangular => {
            let den = (a - b).max(c - b);
            if den > 0.0 {
                (a - c) / (2.0 * den)
            } else {
                0.0
            }
        }
    }
}

/// The winner (best cost S_1, its disparity: the smallest on ties) and S_2, the best cost of the
/// disparities not next to the winner (None where there are none).
#[inline(always)]
fn winner(s: &[u16]) -> (u16, usize, Option<u16>) {
    let key = s
        .iter()
        .enumerate()
        .map(|(k, &v)| ((v as u32) << 16) | k as u32)
        .min()
        .unwrap_or(u32::MAX);
    let (s1, best) = ((key >> 16) as u16, (key & 0xffff) as usize);
    let below = s[..best.saturating_sub(1)].iter().copied().min();
    let above = s[(best + 2).min(s.len())..].iter().copied().min();
    let s2 = match (below, above) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    (s1, best, s2)
}

/// The selection of pixel x from its costs `s` over all disparities. `right_winner(k)`: the right
/// view's winner at x - k, k <= x (for the left-right check). A winner beyond x has its match
/// outside the right image: no check can pass it.
#[inline(always)]
fn pixel(s: &[u16], x: usize, params: &Params, right_winner: impl Fn(usize) -> u32) -> Selected {
    let n = s.len();
    let (s1, best, s2) = winner(s);
    let mut valid = best <= x;
    if let Some(s2) = s2 {
        if params.uniqueness > 0
            && (s2 as u64) * (100 - params.uniqueness as u64) < (s1 as u64) * 100
        {
            valid = false;
        }
    }
    let confidence = match s2 {
        Some(s2) if s2 > 0 => (s2 - s1) as f32 / s2 as f32,
        _ => 0.0,
    };
    if let Some(m) = params.lr_max_diff {
        if valid && best.abs_diff(right_winner(best) as usize) > m as usize {
            valid = false;
        }
    }
    let off = if best > 0 && best + 1 < n {
        subpixel_offset(params.subpixel, s[best - 1], s1, s[best + 1])
    } else {
        0.0
    };
    Selected {
        disparity: best as f32 + off,
        valid,
        confidence,
    }
}

/// One row's outputs.
pub(crate) struct RowOut<'a> {
    pub disparity: &'a mut [f32],
    pub valid: &'a mut [bool],
    pub confidence: &'a mut [f32],
}

/// Selects one row from its costs `row` (W x D); `right` is scratch of W entries.
pub(crate) fn select_row(
    kernel: Kernel,
    row: &[u16],
    d: usize,
    params: &Params,
    right: &mut [u32],
    out: RowOut<'_>,
) {
    match kernel {
        Kernel::Auto => select_row_fast(row, d, params, right, out),
        Kernel::Portable => select_row_body(row, d, params, right, out),
    }
}

#[multiversion::multiversion(targets(
    "x86_64+avx2+avx+popcnt+bmi1+bmi2+lzcnt",
    "x86_64+sse4.2+popcnt"
))]
fn select_row_fast<'o>(row: &[u16], d: usize, params: &Params, right: &mut [u32], out: RowOut<'o>) {
    select_row_body(row, d, params, right, out)
}

#[inline(always)]
fn select_row_body(row: &[u16], d: usize, params: &Params, right: &mut [u32], out: RowOut<'_>) {
    let w = right.len();
    // The right view's winners: the smallest S(x_r + k, k) packed with k (the smallest k on ties),
    // at rev[w - 1 - x_r], so that one pixel's candidates x - k are contiguous.
    right.fill(u32::MAX);
    if params.lr_max_diff.is_some() {
        for x in 0..w {
            let reach = d.min(x + 1);
            let r = &mut right[w - 1 - x..][..reach];
            for (k, (slot, &v)) in r.iter_mut().zip(&row[x * d..][..reach]).enumerate() {
                *slot = (*slot).min(((v as u32) << 16) | k as u32);
            }
        }
    }
    for x in 0..w {
        let p = pixel(&row[x * d..][..d], x, params, |k| {
            right[w - 1 - (x - k)] & 0xffff
        });
        out.disparity[x] = p.disparity;
        out.valid[x] = p.valid;
        out.confidence[x] = p.confidence;
    }
}

/// Rejected pixels filled from their row, favouring the background: each run of invalid pixels
/// takes the smaller of the valid disparities at its two ends (the one end where the run touches
/// the border). Rows with no valid pixel take the nearest filled row's values; with no valid pixel
/// at all the disparities are returned as they are.
pub fn fill_holes(
    disparity: ArrayView2<'_, f32>,
    valid: ArrayView2<'_, bool>,
) -> Result<Array2<f32>> {
    if disparity.dim() != valid.dim() {
        return Err(Error::shape(
            "valid",
            format!("the disparity's size {:?}", disparity.dim()),
            format!("{:?}", valid.dim()),
        ));
    }
    let (h, w) = disparity.dim();
    let mut out = disparity.to_owned();
    let mut filled_row = vec![false; h];
    for y in 0..h {
        let v = valid.row(y);
        if !v.iter().any(|&b| b) {
            continue;
        }
        filled_row[y] = true;
        let mut x = 0;
        while x < w {
            if v[x] {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && !v[x] {
                x += 1;
            }
            let left = (x0 > 0).then(|| out[(y, x0 - 1)]);
            let right = (x < w).then(|| out[(y, x)]);
            let fill = match (left, right) {
                (Some(a), Some(b)) => a.min(b),
                (Some(a), None) => a,
                (None, Some(b)) => b,
                (None, None) => unreachable!("a row with a valid pixel"),
            };
            for xx in x0..x {
                out[(y, xx)] = fill;
            }
        }
    }
    if filled_row.iter().any(|&f| f) {
        // Empty rows: the nearest filled row (the one above on ties).
        let done: Vec<usize> = (0..h).filter(|&y| filled_row[y]).collect();
        for (y, _) in filled_row.iter().enumerate().filter(|(_, &f)| !f) {
            let src = *done
                .iter()
                .min_by_key(|&&r| (r.abs_diff(y), r))
                .unwrap_or(&y);
            let row = out.row(src).to_owned();
            out.row_mut(y).assign(&row);
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests fail loudly by design
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn subpixel_by_hand() {
        // Costs 10, 4, 6 at d - 1, d, d + 1: the parabola's offset (a - c) / (2 (a + c - 2b)) =
        // 4 / 16 = +0.25, toward the cheaper side d + 1.
        assert_eq!(subpixel_offset(Subpixel::Parabola, 10, 4, 6), 0.25);
        // Equiangular: (a - c) / (2 max(a - b, c - b)) = 4 / 12.
        assert!((subpixel_offset(Subpixel::Equiangular, 10, 4, 6) - 1.0 / 3.0).abs() < 1e-7);
        assert_eq!(subpixel_offset(Subpixel::Parabola, 4, 4, 4), 0.0);
        assert_eq!(subpixel_offset(Subpixel::None, 10, 4, 6), 0.0);
    }

    #[test]
    fn uniqueness_and_confidence_by_hand() {
        let p = Params {
            uniqueness: 10,
            lr_max_diff: None,
            subpixel: Subpixel::None,
            ..Params::default()
        };
        // Winner 1 (cost 50); best not next to it: 54 at d = 3. 54 * 90 = 4860 < 5000: not unique.
        let s = [60u16, 50, 52, 54];
        let q = pixel(&s, 9, &p, |_| 0);
        assert_eq!((q.disparity, q.valid), (1.0, false));
        assert!((q.confidence - 4.0 / 54.0).abs() < 1e-7);
        // 60 at d = 3: 5400 >= 5000: unique.
        assert!(pixel(&[70, 50, 52, 60], 9, &p, |_| 0).valid);
        // A winner beyond x (here 1 > 0) is not valid.
        assert!(!pixel(&[70, 50, 52, 60], 0, &p, |_| 0).valid);
    }

    #[test]
    fn the_left_right_check_reads_the_right_winner() {
        let p = Params {
            uniqueness: 0,
            lr_max_diff: Some(1),
            subpixel: Subpixel::None,
            ..Params::default()
        };
        assert!(pixel(&[9, 9, 1, 9], 9, &p, |k| k as u32 + 1).valid);
        assert!(!pixel(&[9, 9, 1, 9], 9, &p, |k| k as u32 + 2).valid);
    }

    #[test]
    fn holes_take_the_background_side() {
        let d = array![
            [5.0f32, 0.0, 0.0, 2.0, 7.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ];
        let v = array![[true, false, false, true, true, false], [false; 6]];
        let f = fill_holes(d.view(), v.view()).unwrap();
        assert_eq!(f.row(0).to_vec(), vec![5.0, 2.0, 2.0, 2.0, 7.0, 7.0]);
        assert_eq!(f.row(1).to_vec(), f.row(0).to_vec());
    }
}
