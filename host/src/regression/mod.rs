//! Accuracy-regression checks (docs/regression.md): the comparison of a `tod eval` run with a
//! stored baseline ([`compare`]), the per-frame statistics and side-by-side overlays behind it
//! ([`frames`]), the bit-level golden vectors of the core ([`golden`]) and the SHA-256 that
//! names a bundle in a baseline ([`sha256`]), and deliberately broken bundles for showing that
//! the check works ([`perturb`]).

pub mod compare;
pub mod frames;
pub mod golden;
pub mod perturb;
pub mod sha256;
