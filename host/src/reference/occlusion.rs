//! Float reference of the occlusion-edge stage (spec §4), from the same inputs as
//! `tod_core::occlusion`: the feature vector of every atomic edge and the classifier score in
//! f64, with no rounding anywhere.
//!
//! Every feature is given in the same unit as the core's fixed-point feature (a Q0.16 feature
//! as its real value times 65536, a Q0.24 one times 2^24, a 1/256 feature times 256, the pixel
//! count as a count), so the two can be compared per feature in LSB. Definitions: the table in
//! `tod_core::occlusion`; colour bins and texture bins are the core's own functions (they are
//! integer maps of integer inputs, exact in both).

// Dense linear algebra and per-channel loops read clearer with indices.
#![allow(clippy::needless_range_loop)]

use anyhow::{bail, ensure, Result};
use tod_core::atomic_edges::AtomicEdge;
use tod_core::occlusion::{
    colour_bin, texture_bin, BINS, COLOUR_CHANNELS, FEATURES, F_AREA_MAX, F_AREA_MIN,
    F_CHI2_COLOUR, F_CHI2_TEXTURE, F_DMEAN_I, F_E_MAX, F_E_MEAN, F_E_STD, F_L1_COLOUR, F_LENGTH,
    F_MEAN_I_MAX, F_MEAN_I_MIN, F_MEAN_T_MAX, F_MEAN_T_MIN, F_ORIENT_COS, F_ORIENT_SIN, F_ROW,
    REGION_BINS,
};

/// The inputs of the stage for one layer, all row-major `width · height`.
#[derive(Clone, Copy, Debug)]
pub struct OcclusionInput<'a> {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// RGB, 8 bit.
    pub rgb: &'a [[u8; 3]],
    /// Edge map E, u16 Q0.16.
    pub edges: &'a [u16],
    /// Superpixel labels `0..regions`.
    pub labels: &'a [u16],
    /// Number of labels.
    pub regions: usize,
    /// Edge ids: 0 none, else 1 + index into `table`.
    pub edge_id: &'a [u16],
    /// The atomic-edge table.
    pub table: &'a [AtomicEdge],
}

#[derive(Clone, Default)]
struct Region {
    n: f64,
    sum: [f64; 4],
    hist: [f64; REGION_BINS],
}

/// The feature vectors of every atomic edge in f64 (units of the core's features).
pub fn features(inp: &OcclusionInput<'_>) -> Result<Vec<[f64; FEATURES]>> {
    let (w, h) = (inp.width, inp.height);
    let n = w * h;
    ensure!(w > 0 && h > 0, "empty image");
    ensure!(
        inp.rgb.len() == n
            && inp.edges.len() == n
            && inp.labels.len() == n
            && inp.edge_id.len() == n,
        "input sizes differ from {w}x{h}"
    );
    let intensity = |x: usize, y: usize| {
        let p = inp.rgb[y * w + x];
        f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])
    };
    let mut reg = vec![Region::default(); inp.regions];
    let mut pix: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); inp.table.len()];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let l = usize::from(inp.labels[i]);
            if l >= inp.regions {
                bail!(
                    "label {l} at ({x}, {y}) is not below {} regions",
                    inp.regions
                );
            }
            let p = inp.rgb[i];
            let (r, g, b) = (u32::from(p[0]), u32::from(p[1]), u32::from(p[2]));
            let col = [r + g + b, r + 255 - g, r + g + 510 - 2 * b];
            let t = (intensity((x + 1).min(w - 1), y) - intensity(x.saturating_sub(1), y)).abs()
                + (intensity(x, (y + 1).min(h - 1)) - intensity(x, y.saturating_sub(1))).abs();
            let rg = &mut reg[l];
            rg.n += 1.0;
            for c in 0..COLOUR_CHANNELS {
                rg.sum[c] += f64::from(col[c]);
                rg.hist[c * BINS + colour_bin(c, col[c])] += 1.0;
            }
            rg.sum[3] += t;
            rg.hist[3 * BINS + texture_bin(t as u32)] += 1.0;
            let id = usize::from(inp.edge_id[i]);
            if id != 0 {
                let Some(list) = pix.get_mut(id - 1) else {
                    bail!(
                        "edge id {id} at ({x}, {y}) beyond the table of {}",
                        inp.table.len()
                    );
                };
                list.push((x as f64, y as f64, f64::from(inp.edges[i])));
            }
        }
    }
    let area = n as f64;
    let mut out = Vec::with_capacity(inp.table.len());
    for (e, px) in inp.table.iter().zip(&pix) {
        let mut f = [0.0; FEATURES];
        let k = px.len() as f64;
        if !px.is_empty() {
            let mean = px.iter().map(|p| p.2).sum::<f64>() / k;
            f[F_E_MEAN] = mean;
            f[F_E_MAX] = px.iter().map(|p| p.2).fold(0.0, f64::max);
            f[F_E_STD] = (px.iter().map(|p| (p.2 - mean).powi(2)).sum::<f64>() / k).sqrt();
            f[F_LENGTH] = k;
            let mx = px.iter().map(|p| p.0).sum::<f64>() / k;
            let my = px.iter().map(|p| p.1).sum::<f64>() / k;
            let sxx: f64 = px.iter().map(|p| (p.0 - mx).powi(2)).sum();
            let syy: f64 = px.iter().map(|p| (p.1 - my).powi(2)).sum();
            let sxy: f64 = px.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            if sxx + syy > 0.0 {
                f[F_ORIENT_COS] = (sxx - syy) / (sxx + syy) * 65536.0;
                f[F_ORIENT_SIN] = (2.0 * sxy).abs() / (sxx + syy) * 65536.0;
            }
            f[F_ROW] = my / h as f64 * 65536.0;
        }
        let (Some(ra), Some(rb)) = (reg.get(usize::from(e.a)), reg.get(usize::from(e.b))) else {
            bail!(
                "edge ({}, {}) names a region beyond {}",
                e.a,
                e.b,
                inp.regions
            );
        };
        f[F_AREA_MIN] = ra.n.min(rb.n) / area * 16_777_216.0;
        f[F_AREA_MAX] = ra.n.max(rb.n) / area * 16_777_216.0;
        if ra.n > 0.0 && rb.n > 0.0 {
            for c in 0..4 {
                f[F_DMEAN_I + c] = (ra.sum[c] / ra.n - rb.sum[c] / rb.n).abs() * 256.0;
            }
            let (ia, ib) = (ra.sum[0] / ra.n * 256.0, rb.sum[0] / rb.n * 256.0);
            f[F_MEAN_I_MIN] = ia.min(ib);
            f[F_MEAN_I_MAX] = ia.max(ib);
            let (ta, tb) = (ra.sum[3] / ra.n * 256.0, rb.sum[3] / rb.n * 256.0);
            f[F_MEAN_T_MIN] = ta.min(tb);
            f[F_MEAN_T_MAX] = ta.max(tb);
            let (mut chi_c, mut l1_c, mut chi_t) = (0.0, 0.0, 0.0);
            for i in 0..REGION_BINS {
                let (p, q) = (ra.hist[i] / ra.n, rb.hist[i] / rb.n);
                if p + q == 0.0 {
                    continue;
                }
                let term = (p - q).powi(2) / (p + q);
                if i < COLOUR_CHANNELS * BINS {
                    chi_c += term;
                    l1_c += (p - q).abs();
                } else {
                    chi_t += term;
                }
            }
            f[F_CHI2_COLOUR] = chi_c / 6.0 * 65536.0;
            f[F_L1_COLOUR] = l1_c / 6.0 * 65536.0;
            f[F_CHI2_TEXTURE] = chi_t / 2.0 * 65536.0;
        }
        out.push(f);
    }
    Ok(out)
}

/// A linear classifier in real units: `score = clamp(bias + Σ weights[j] · x[j], 0, 1)`, `x`
/// in the units of the core's features.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearScore {
    /// Score per feature unit.
    pub weights: [f64; FEATURES],
    /// Intercept.
    pub bias: f64,
}

impl LinearScore {
    /// The unclamped linear response.
    pub fn response(&self, x: &[f64; FEATURES]) -> f64 {
        self.bias + self.weights.iter().zip(x).map(|(w, x)| w * x).sum::<f64>()
    }

    /// The score clamped to [0, 1].
    pub fn score(&self, x: &[f64; FEATURES]) -> f64 {
        self.response(x).clamp(0.0, 1.0)
    }
}

/// The occlusion map in real units (`score_k · E`, E in Q0.16 LSB), 0 off the boundaries.
pub fn occlusion_map(edges: &[u16], edge_id: &[u16], scores: &[f64]) -> Vec<f64> {
    edges
        .iter()
        .zip(edge_id)
        .map(
            |(&e, &id)| match usize::from(id).checked_sub(1).and_then(|k| scores.get(k)) {
                Some(s) => s * f64::from(e),
                None => 0.0,
            },
        )
        .collect()
}

/// The release's fused map `O² + (1 − O)·U` (O, U in Q0.16 read as value / 65536), normalised
/// so its maximum is 65535 (all 0 when it is 0 everywhere), in f64.
pub fn fuse_with_ucm(occ: &[u16], ucm: &[u16]) -> Vec<f64> {
    let f: Vec<f64> = occ
        .iter()
        .zip(ucm)
        .map(|(&o, &u)| {
            let (o, u) = (f64::from(o) / 65536.0, f64::from(u) / 65536.0);
            o * o + (1.0 - o) * u
        })
        .collect();
    let max = f.iter().copied().fold(0.0, f64::max);
    f.iter()
        .map(|v| if max > 0.0 { v / max * 65535.0 } else { 0.0 })
        .collect()
}
