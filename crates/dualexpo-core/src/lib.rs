//! dualexpo-core: the real-time parts of dual-exposure stereo (Choi et al., CVPR 2025) in pure Rust.
//!
//! * [`metrics`]: histogram, skewness S and extreme-pixel ratios L, H (paper Eq. 2-3).
//! * [`control`]: ADEC (Algorithm 1) and the baselines AverageAE, GradientAE and a fixed pair.
//! * [`formation`]: the image-formation model (Eq. 1) with a physical camera and the paper's recipe.
//! * [`sgm`]: dual-exposure semi-global matching: census costs of each exposure fused with the
//!   paper's weights (Eq. 11 at the cost level), aggregated along paths, selected and checked.
//! * [`paper`]: the paper's constants, the defaults of everything above.

pub mod control;
pub mod correlation;
pub mod error;
pub mod formation;
pub mod image;
pub mod metrics;
pub mod paper;
pub mod raycast;
pub mod rng;
pub mod sgm;

pub use error::{alloc, reserve, Error, Result};
/// The primitives' ray casting, at its former path (`raycast::prims`).
pub use raycast::prims;
