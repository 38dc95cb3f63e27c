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

/// Per row of `height`-row label maps (0 ignore, 1 free space, >= 2 obstacle), the leftmost
/// and rightmost column (exclusive) holding free space in any of them; `None` for a row
/// without.
pub fn road_rows<'a>(
    labels: impl Iterator<Item = &'a image::GrayImage>,
    height: u32,
) -> Vec<Option<(u32, u32)>> {
    let mut rows: Vec<Option<(u32, u32)>> = vec![None; height as usize];
    for map in labels {
        let w = map.width() as usize;
        for (row, extent) in map.as_raw().chunks_exact(w.max(1)).zip(rows.iter_mut()) {
            let first = row.iter().position(|&l| l == 1);
            let last = row.iter().rposition(|&l| l == 1);
            if let (Some(a), Some(b)) = (first, last) {
                let (a, b) = (a as u32, b as u32 + 1);
                *extent = Some(extent.map_or((a, b), |(x0, x1)| (x0.min(a), x1.max(b))));
            }
        }
    }
    rows
}

/// `near` grown to hold the free space of `road` (from [`road_rows`]) in its rows and below
/// them: the same top row, the columns and bottom row of the road there. Nesting stays:
/// the region only grows.
pub fn cover_road(near: Rect, road: &[Option<(u32, u32)>]) -> Rect {
    let (mut x0, mut x1) = (near.x, near.right());
    let mut y1 = near.bottom();
    for (y, extent) in road.iter().enumerate().skip(near.y as usize) {
        if let Some((a, b)) = *extent {
            x0 = x0.min(a);
            x1 = x1.max(u64::from(b));
            y1 = y1.max(y as u64 + 1);
        }
    }
    Rect::new(
        x0,
        near.y,
        (x1 - u64::from(x0)) as u32,
        (y1 - u64::from(near.y)) as u32,
    )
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

    #[test]
    fn the_near_region_grows_to_the_road_below_its_top() {
        let mut a = image::GrayImage::new(10, 6);
        let mut b = image::GrayImage::new(10, 6);
        // Road in rows 1..6 of a (columns 3..7) and in row 4 of b (columns 1..9); an
        // obstacle label (2) at the far right of row 5 is not road.
        for y in 1..6 {
            for x in 3..7 {
                a.put_pixel(x, y, image::Luma([1]));
            }
        }
        for x in 1..9 {
            b.put_pixel(x, 4, image::Luma([1]));
        }
        a.put_pixel(9, 5, image::Luma([2]));
        let rows = road_rows([&a, &b].into_iter(), 6);
        assert_eq!(rows[0], None);
        assert_eq!(rows[1], Some((3, 7)));
        assert_eq!(rows[4], Some((1, 9)));
        assert_eq!(rows[5], Some((3, 7)));
        // From row 2 down: columns 1..9, bottom row 5.
        assert_eq!(
            cover_road(Rect::new(4, 2, 2, 2), &rows),
            Rect::new(1, 2, 8, 4)
        );
        // Rows above the region's top do not count; a region already wider keeps its width.
        assert_eq!(
            cover_road(Rect::new(0, 5, 10, 1), &rows),
            Rect::new(0, 5, 10, 1)
        );
        assert_eq!(
            cover_road(Rect::new(4, 2, 2, 2), &[]),
            Rect::new(4, 2, 2, 2)
        );
    }
}
