//! The whole per-frame chain of stages.
