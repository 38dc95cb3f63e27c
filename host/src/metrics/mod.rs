//! Evaluation metrics of ALGORITHM.md §8: pixel-level ROC, average precision, FPR at 95 % TPR
//! and best F1 of probability maps ([`pixel`]), and recall of ranked boxes against ground-truth
//! instance boxes, overall and by distance band ([`instance`]).
//!
//! Both accumulate exact integer counts per frame, so pooling a set is a sum and the result
//! does not depend on frame order or on how work is spread over threads. `docs/metrics.md`
//! states every definition and convention with hand-checked numbers.

pub mod instance;
pub mod pixel;
