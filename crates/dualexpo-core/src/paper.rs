//! The paper's constants (Choi et al., CVPR 2025, Sec. 4 and supplement), in one place: every
//! default in the core, the bindings and the Python API reads them from here.

/// Step size alpha of Algorithm 1 (Eq. 4-5).
pub const ALPHA: f64 = 0.5;
/// Extreme-pixel threshold tau_h of the wide-DR test.
pub const TAU_H: f64 = 0.05;
/// Largest exposure gap tau_de (EV) before the hold branch.
pub const GAP_EV: f64 = 2.5;
/// T_low = floor(LOW_THRESHOLD K): levels at or below it count in L (Eq. 3).
pub const LOW_THRESHOLD: f64 = 0.05;
/// T_high = floor(HIGH_THRESHOLD K): levels at or above it count in H (Eq. 3).
pub const HIGH_THRESHOLD: f64 = 0.95;
/// Default exposure bounds (EV): wide enough not to bind within +-8 EV of the reference exposure.
pub const EV_MIN: f64 = -10.0;
pub const EV_MAX: f64 = 10.0;
/// Thresholds alpha and beta of the fusion's trapezoidal weight W (Eq. 10).
pub const WEIGHT_ALPHA: f64 = 0.02;
pub const WEIGHT_BETA: f64 = 0.98;
