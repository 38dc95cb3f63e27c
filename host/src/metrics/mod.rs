//! Evaluation metrics of ALGORITHM.md §8: pixel-level ROC, average precision, FPR at 95 % TPR
//! and best F1 of probability maps ([`pixel`]), recall of ranked boxes against ground-truth
//! instance boxes, overall and by distance band ([`instance`]), and the BSDS boundary
//! benchmark ([`boundary`], with its thinning [`thin`] and one-to-one [`matching`]).
//!
//! All accumulate exact integer counts per frame or image, so pooling a set is a sum and the
//! result does not depend on order or on how work is spread over threads. `docs/metrics.md`
//! and `docs/edges-benchmark.md` state every definition and convention with hand-checked
//! numbers.

pub mod boundary;
pub mod instance;
pub mod matching;
pub mod pixel;
pub mod thin;
