//! Pseudo-distance layers from the training obstacles (spec §1).
//!
//! Every obstacle gives two cues, the pixel distance of its box centre from the image bottom
//! and its pixel area; both are min-max normalised and clustered by k-means into K groups,
//! sorted near to far by their mean distance from the bottom. Layer k's region is the bounding
//! rectangle of the obstacles of clusters k..K, grown by a margin and clipped to the frame, so
//! the regions nest (R_1 ⊃ … ⊃ R_K) by construction.
//!
//! k-means is deterministic without a random generator: the centres start at the quantiles of
//! the distance cue (the cue that orders the layers), and Lloyd iterations run until no
//! assignment changes.

use anyhow::{bail, Result};
use tod_core::layers::{LayerFrame, MAX_LAYERS};
use tod_core::Rect;

/// Settings of the layer learning.
#[derive(Clone, Copy, Debug)]
pub struct LayerParams {
    /// Number of layers K (1..=4; the paper's best is 4).
    pub layers: usize,
    /// Pixels added on every side of a layer's bounding rectangle (the release's stored
    /// layers leave a few tens of pixels around the obstacles).
    pub margin: u32,
    /// Most Lloyd iterations.
    pub max_iterations: usize,
}

impl Default for LayerParams {
    fn default() -> Self {
        Self {
            layers: 4,
            margin: 48,
            max_iterations: 100,
        }
    }
}

/// The result: the regions near to far and the cluster of every obstacle.
#[derive(Clone, Debug)]
pub struct Layers {
    /// Regions R_1..R_K (shift 0; the caller may change the working scales).
    pub frames: Vec<LayerFrame>,
    /// Cluster (0 = nearest) of each input box.
    pub assignment: Vec<usize>,
    /// Cluster centres in normalised (distance, area) coordinates, near to far.
    pub centres: Vec<[f64; 2]>,
}

/// Learns the layers from obstacle boxes of `width` x `height` frames.
pub fn learn(boxes: &[Rect], width: u32, height: u32, params: &LayerParams) -> Result<Layers> {
    let k = params.layers;
    if k == 0 || k > MAX_LAYERS {
        bail!("layer count {k} outside 1..={MAX_LAYERS}");
    }
    if boxes.len() < k {
        bail!(
            "{} training obstacles cannot make {k} layers (need at least one per layer)",
            boxes.len()
        );
    }
    let cue = |b: &Rect| {
        let cy = b.y as f64 + b.h as f64 / 2.0;
        [height as f64 - cy, b.area() as f64]
    };
    let raw: Vec<[f64; 2]> = boxes.iter().map(cue).collect();
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in &raw {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let pts: Vec<[f64; 2]> = raw
        .iter()
        .map(|p| {
            let mut q = [0.0; 2];
            for d in 0..2 {
                let span = hi[d] - lo[d];
                q[d] = if span > 0.0 {
                    (p[d] - lo[d]) / span
                } else {
                    0.0
                };
            }
            q
        })
        .collect();
    // Initial centres: the points at the quantiles (i + 1/2) / k of the distance cue.
    let mut order: Vec<usize> = (0..pts.len()).collect();
    order.sort_by(|&a, &b| pts[a][0].total_cmp(&pts[b][0]).then(a.cmp(&b)));
    let mut centres: Vec<[f64; 2]> = (0..k)
        .map(|i| pts[order[((2 * i + 1) * pts.len()) / (2 * k)]])
        .collect();
    let mut assignment = vec![usize::MAX; pts.len()];
    for _ in 0..params.max_iterations {
        let mut changed = false;
        for (i, p) in pts.iter().enumerate() {
            let best = (0..k)
                .min_by(|&a, &b| dist2(p, &centres[a]).total_cmp(&dist2(p, &centres[b])))
                .unwrap_or(0);
            if assignment[i] != best {
                assignment[i] = best;
                changed = true;
            }
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&[f64; 2]> = pts
                .iter()
                .zip(&assignment)
                .filter(|(_, &a)| a == c)
                .map(|(p, _)| p)
                .collect();
            if !members.is_empty() {
                let m = members.len() as f64;
                *centre = [
                    members.iter().map(|p| p[0]).sum::<f64>() / m,
                    members.iter().map(|p| p[1]).sum::<f64>() / m,
                ];
            }
        }
        if !changed {
            break;
        }
    }
    // Near to far: ascending distance from the bottom; empty clusters are dropped.
    let mut used: Vec<usize> = (0..k).filter(|c| assignment.contains(c)).collect();
    used.sort_by(|&a, &b| centres[a][0].total_cmp(&centres[b][0]).then(a.cmp(&b)));
    let rank: Vec<usize> = (0..k)
        .map(|c| used.iter().position(|&u| u == c).unwrap_or(0))
        .collect();
    let assignment: Vec<usize> = assignment.iter().map(|&a| rank[a]).collect();
    let centres: Vec<[f64; 2]> = used.iter().map(|&c| centres[c]).collect();
    let mut frames = Vec::with_capacity(used.len());
    for layer in 0..used.len() {
        let mut x0 = u32::MAX;
        let mut y0 = u32::MAX;
        let mut x1 = 0u64;
        let mut y1 = 0u64;
        for (b, _) in boxes.iter().zip(&assignment).filter(|(_, &a)| a >= layer) {
            x0 = x0.min(b.x);
            y0 = y0.min(b.y);
            x1 = x1.max(b.right());
            y1 = y1.max(b.bottom());
        }
        let m = params.margin;
        let x0 = x0.saturating_sub(m);
        let y0 = y0.saturating_sub(m);
        let x1 = (x1 + m as u64).min(width as u64) as u32;
        let y1 = (y1 + m as u64).min(height as u64) as u32;
        frames.push(LayerFrame {
            rect: Rect::new(
                x0,
                y0,
                x1.saturating_sub(x0).max(1),
                y1.saturating_sub(y0).max(1),
            ),
            shift: 0,
        });
    }
    Ok(Layers {
        frames,
        assignment,
        centres,
    })
}

fn dist2(a: &[f64; 2], b: &[f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_well_separated_groups_give_three_nested_layers() {
        // Near and big at the bottom, middle, far and tiny near the horizon.
        let mut boxes = Vec::new();
        for i in 0..5 {
            boxes.push(Rect::new(800 + 20 * i, 850, 200, 120)); // near
            boxes.push(Rect::new(900 + 10 * i, 600, 60, 40)); // middle
            boxes.push(Rect::new(1000 + 5 * i, 420, 12, 10)); // far
        }
        let p = LayerParams {
            layers: 3,
            margin: 10,
            ..LayerParams::default()
        };
        let l = learn(&boxes, 2048, 1024, &p).unwrap();
        assert_eq!(l.frames.len(), 3);
        for (b, &a) in boxes.iter().zip(&l.assignment) {
            let want = if b.y == 850 {
                0
            } else if b.y == 600 {
                1
            } else {
                2
            };
            assert_eq!(a, want, "{b:?}");
        }
        // R_3: the far boxes (x 1000..1032, y 420..430) plus 10 px.
        assert_eq!(l.frames[2].rect, Rect::new(990, 410, 52, 30));
        // R_1 holds everything: x 800..1080, y 420..970, plus 10 px.
        assert_eq!(l.frames[0].rect, Rect::new(790, 410, 300, 570));
        for w in l.frames.windows(2) {
            assert_eq!(w[0].rect.intersection(&w[1].rect), Some(w[1].rect));
        }
    }

    #[test]
    fn too_few_obstacles_is_an_error() {
        let boxes = [Rect::new(0, 0, 5, 5)];
        assert!(learn(&boxes, 64, 64, &LayerParams::default()).is_err());
        assert!(learn(
            &boxes,
            64,
            64,
            &LayerParams {
                layers: 0,
                ..Default::default()
            }
        )
        .is_err());
    }

    #[test]
    fn margins_are_clipped_to_the_frame() {
        let boxes = [Rect::new(0, 0, 10, 10), Rect::new(50, 50, 14, 14)];
        let p = LayerParams {
            layers: 1,
            margin: 100,
            ..LayerParams::default()
        };
        let l = learn(&boxes, 64, 64, &p).unwrap();
        assert_eq!(l.frames[0].rect, Rect::new(0, 0, 64, 64));
    }
}
