//! Ray casting against primitives: hand-computed hits of each shape, and the hierarchy against
//! testing every primitive on random scenes.
#![allow(clippy::unwrap_used)] // tests fail loudly by design

use dualexpo_core::prims::*;
use proptest::prelude::*;

/// world -> local of a shape scaled by `s` about `c` (axis-aligned).
fn scaled(c: [f32; 3], s: [f32; 3]) -> [[f32; 4]; 3] {
    [
        [1.0 / s[0], 0.0, 0.0, -c[0] / s[0]],
        [0.0, 1.0 / s[1], 0.0, -c[1] / s[1]],
        [0.0, 0.0, 1.0 / s[2], -c[2] / s[2]],
    ]
}

fn prim(shape: Shape, to_local: [[f32; 4]; 3], param: f32) -> Prim {
    Prim {
        shape,
        to_local,
        param,
    }
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-4 * (1.0 + b.abs())
}

#[test]
fn each_shape_by_hand() {
    let o = [0.0, 0.0, 0.0];
    let z = [0.0, 0.0, 1.0];
    // A sphere of radius 2 at z = 10: front at z = 8.
    let b = Bvh::new(vec![prim(
        Shape::Sphere,
        scaled([0.0, 0.0, 10.0], [2.0; 3]),
        0.0,
    )])
    .unwrap();
    let h = b.first(&o, &z, 1e-4, f32::INFINITY);
    assert!(close(h.t, 8.0) && h.id == 0, "{h:?}");
    // A direction of length 2 halves t.
    assert!(close(
        b.first(&o, &[0.0, 0.0, 2.0], 1e-4, f32::INFINITY).t,
        4.0
    ));
    // A box 1 x 2 x 4 (half sizes) at z = 10: its face z = 6, face code 2 * 2 + 0 (normal -z).
    let b = Bvh::new(vec![prim(
        Shape::Box,
        scaled([0.0, 0.0, 10.0], [1.0, 2.0, 4.0]),
        0.0,
    )])
    .unwrap();
    let h = b.first(&o, &z, 1e-4, f32::INFINITY);
    assert!(close(h.t, 6.0) && h.part == 4, "{h:?}");
    // The same box rotated 45 degrees about y: the ray meets its edge at z = 10 - sqrt(2).
    let (c, s) = (
        std::f32::consts::FRAC_1_SQRT_2,
        std::f32::consts::FRAC_1_SQRT_2,
    );
    // local = R^T (world - centre), R about y by 45 degrees; unit cube.
    let rot = [
        [c, 0.0, -s, 10.0 * s],
        [0.0, 1.0, 0.0, 0.0],
        [s, 0.0, c, -10.0 * c],
    ];
    let b = Bvh::new(vec![prim(Shape::Box, rot, 0.0)]).unwrap();
    assert!(close(
        b.first(&o, &z, 1e-4, f32::INFINITY).t,
        10.0 - 2f32.sqrt()
    ));
    // A cylinder of radius 1, half height 1, at z = 5: seen from the side at z = 4 (part 0); from
    // above (ray going down +y from y = -10) its cap y = -1 (part 2) at t = 9.
    let b = Bvh::new(vec![prim(
        Shape::Cylinder,
        scaled([0.0, 0.0, 5.0], [1.0; 3]),
        0.0,
    )])
    .unwrap();
    let h = b.first(&o, &z, 1e-4, f32::INFINITY);
    assert!(close(h.t, 4.0) && h.part == 0, "{h:?}");
    let h = b.first(&[0.0, -10.0, 5.0], &[0.0, 1.0, 0.0], 1e-4, f32::INFINITY);
    assert!(close(h.t, 9.0) && h.part == 2, "{h:?}");
    // A torus (major 1, minor 0.25) at z = 5: the ray along its axis (y) through the hole misses;
    // along z through its centre it meets the tube at z = 5 - 1.25.
    let b = Bvh::new(vec![prim(
        Shape::Torus,
        scaled([0.0, 0.0, 5.0], [1.0; 3]),
        0.25,
    )])
    .unwrap();
    assert_eq!(
        b.first(&[0.0, -10.0, 5.0], &[0.0, 1.0, 0.0], 1e-4, f32::INFINITY)
            .id,
        MISS
    );
    let h = b.first(&o, &z, 1e-4, f32::INFINITY);
    assert!((h.t - 3.75).abs() < 1e-3, "{h:?}");
    // Down the tube's centre line x = 1: enters at y = -0.25.
    let h = b.first(&[1.0, -10.0, 5.0], &[0.0, 1.0, 0.0], 1e-4, f32::INFINITY);
    assert!((h.t - 9.75).abs() < 1e-3, "{h:?}");
    // From inside a box (a room), the wall ahead: the face z = +1 seen from inside, normal -z.
    let b = Bvh::new(vec![prim(Shape::Box, scaled([0.0; 3], [3.0; 3]), 0.0)]).unwrap();
    let h = b.first(&o, &z, 1e-4, f32::INFINITY);
    assert!(close(h.t, 3.0) && h.part == 4, "{h:?}");
}

#[test]
fn segments_and_limits() {
    let b = Bvh::new(vec![prim(
        Shape::Sphere,
        scaled([0.0, 0.0, 10.0], [2.0; 3]),
        0.0,
    )])
    .unwrap();
    let (o, z) = ([0.0; 3], [0.0, 0.0, 1.0]);
    assert!(b.any(&o, &z, 1e-4, f32::INFINITY));
    assert!(!b.any(&o, &z, 1e-4, 7.9)); // stops before the sphere
    assert!(b.any(&o, &z, 1e-4, 8.1));
    assert!(!b.any(&o, &[0.0, 0.0, -1.0], 1e-4, f32::INFINITY));
    // cast_* check their shapes.
    assert!(cast_any(&b, &[o], &[z, z], &[1.0], 1e-4).is_err());
    assert!(cast_first(&b, &[o, o, o], &[z, z], 1e-4).is_err());
    assert_eq!(cast_first(&b, &[o], &[z, z], 1e-4).unwrap().len(), 2);
}

#[test]
fn bad_maps_and_radii_are_named_errors() {
    let zero = [[0.0; 4]; 3];
    let e = Bvh::new(vec![prim(Shape::Box, zero, 0.0)]).err().unwrap();
    assert_eq!(e.arg(), "xforms");
    let e = Bvh::new(vec![prim(Shape::Torus, scaled([0.0; 3], [1.0; 3]), 1.5)])
        .err()
        .unwrap();
    assert_eq!(e.arg(), "params");
    assert!(Shape::from_code(9).is_err());
    assert!(
        Bvh::new(vec![])
            .unwrap()
            .first(&[0.0; 3], &[0.0, 0.0, 1.0], 1e-4, f32::INFINITY)
            .id
            == MISS
    );
}

fn arb_prim() -> impl Strategy<Value = Prim> {
    (
        0u8..4,
        prop::array::uniform3(-6.0f32..6.0),
        prop::array::uniform3(0.2f32..2.0),
        -3.2f32..3.2,
        0.1f32..0.6,
    )
        .prop_map(|(k, c, s, yaw, minor)| {
            let (cy, sy) = (yaw.cos(), yaw.sin());
            // local = S^-1 R^T (world - c), R about y.
            let rt = [[cy, 0.0, -sy], [0.0, 1.0, 0.0], [sy, 0.0, cy]];
            let mut m = [[0.0f32; 4]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] = rt[i][j] / s[i];
                }
                m[i][3] = -(0..3).map(|j| m[i][j] * c[j]).sum::<f32>();
            }
            prim(Shape::from_code(k).unwrap(), m, minor)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// The hierarchy finds the same nearest hit as testing every primitive.
    #[test]
    fn bvh_agrees_with_brute_force(prims in prop::collection::vec(arb_prim(), 1..40),
                                   dirs in prop::collection::vec(prop::array::uniform3(-1.0f32..1.0), 50)) {
        let bvh = Bvh::new(prims.clone()).unwrap();
        let o = [0.3, -0.2, -12.0];
        for mut d in dirs {
            d[2] = 1.0;
            let a = bvh.first(&o, &d, 1e-4, f32::INFINITY);
            let b = first_brute(&prims, &o, &d, 1e-4);
            prop_assert!(a.id == b.id || (a.t - b.t).abs() < 1e-5, "{a:?} vs {b:?}");
            prop_assert!((a.t - b.t).abs() < 1e-4 * (1.0 + b.t.abs()) || (a.t.is_infinite() && b.t.is_infinite()));
            prop_assert_eq!(bvh.any(&o, &d, 1e-4, f32::INFINITY), b.id != MISS);
        }
    }
}
