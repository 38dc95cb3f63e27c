//! Deliberately broken bundles, to show that the regression check catches a worse detector
//! (`host/tests/regression_cli.rs`, docs/regression.md). Not for production use.
//!
//! [`regressor`] rewrites the leaf values (u16 Q0.16 in the `a` field of a leaf node, see
//! `docs/model-format.md`, section `RFRG`) of every `every`-th tree of the proposal
//! regression forest to `65535 − value`, so those trees score good boxes low and bad boxes
//! high; every other section is copied unchanged and the bundle is re-laid out with
//! [`crate::bundle::BundleWriter`] (new CRCs).

use crate::bundle::BundleWriter;
use anyhow::{anyhow, bail, Result};
use tod_core::bundle::{read_u16, read_u32, Bundle};
use tod_core::regressor::TAG;

/// The bundle `bytes` with the leaves of trees 0, `every`, 2·`every`, … inverted.
pub fn regressor(bytes: &[u8], every: usize) -> Result<Vec<u8>> {
    if every == 0 {
        bail!("perturb every 0th tree: expected 1 or more");
    }
    let b = Bundle::parse(bytes).map_err(|e| anyhow!("{e}"))?;
    let mut w = BundleWriter::new();
    let mut found = false;
    for i in 0..b.len() {
        let s = b
            .section_at(i)
            .ok_or_else(|| anyhow!("section {i} unreadable"))?;
        let mut data = s.data.to_vec();
        if s.tag == TAG {
            found = true;
            let trees = read_u16(&data, 10).ok_or_else(|| anyhow!("RFRG header"))? as usize;
            let starts: Vec<usize> = (0..=trees)
                .map(|t| read_u32(&data, 16 + 4 * t).map(|v| v as usize))
                .collect::<Option<_>>()
                .ok_or_else(|| anyhow!("RFRG tree starts"))?;
            let nodes0 = 16 + 4 * (trees + 1);
            for t in (0..trees).step_by(every) {
                for n in starts[t]..starts[t + 1] {
                    let at = nodes0 + 12 * n;
                    let child = read_u32(&data, at + 8).ok_or_else(|| anyhow!("RFRG node {n}"))?;
                    if child == 0 {
                        let v = read_u32(&data, at).ok_or_else(|| anyhow!("RFRG node {n}"))?;
                        let inv = 65535u32.saturating_sub(v.min(65535));
                        data[at..at + 4].copy_from_slice(&inv.to_le_bytes());
                    }
                }
            }
        }
        w.section(s.tag, data)?;
    }
    if !found {
        bail!("the bundle has no RFRG (regression forest) section");
    }
    w.finish()
}
