//! Per-layer limits of the size prior (SPRI version 2) in the detector: each layer's
//! proposals obey its own limit, the limits change what a layer proposes, and a bundle whose
//! limit count differs from its layer count is refused.

mod common;

use tod_core::bundle::Bundle;
use tod_core::config::{Camera, FusionMode, PipelineConfig};
use tod_core::detector::{self, DetectorConfig, Models, Output, Stage};
use tod_core::layers::LayerFrame;
use tod_core::prob_map::ScoredBox;
use tod_core::proposals::{SizeBand, SizePrior, PRIOR_TAG};
use tod_core::{ImageView, ModelError, Rect};
use tod_host::bundle::BundleWriter;
use tod_host::train::size_prior;

const W: usize = 512;
const H: usize = 256;

/// Limits of the two layers below: the near one searches centre rows 150..256 for boxes of
/// height 12-80, the far one rows 80..150 for height 2-24.
fn limits() -> Vec<SizeBand> {
    let limit = |rows: (u16, u16), h: (u16, u16), w: (u16, u16)| SizeBand {
        row_lo: rows.0,
        row_hi: rows.1,
        h_lo: h.0,
        h_hi: h.1,
        w_lo: w.0,
        w_hi: w.1,
        area_lo: 1,
        area_hi: u32::from(h.1) * u32::from(w.1),
    };
    vec![
        limit((150, 256), (12, 80), (12, 160)),
        limit((80, 150), (2, 24), (2, 48)),
    ]
}

/// A plain-edges bundle (proposals on the fused edges; no occlusion classifier or regressor,
/// so `detect` stops after the layers' proposals) of two layers with `limits`. On test frame
/// 1 the near layer proposes 500 boxes without limits and 16 with them, the far one 118 and 7.
fn bundle(limits: Option<&[SizeBand]>) -> Vec<u8> {
    let cam = Camera {
        focal_q16: 565 << 16,
        height_mm: 1200,
        horizon_q16: 100 << 16,
    };
    let layers = [
        LayerFrame {
            rect: Rect::new(0, 60, 512, 196),
            shift: 0,
        },
        LayerFrame {
            rect: Rect::new(128, 80, 256, 80),
            shift: 0,
        },
    ];
    let mut conf = PipelineConfig::new(W, H, cam, FusionMode::FarToNear, &layers).unwrap();
    conf.plain_edges = true;
    let cb = common::conf_section(&conf);
    let edgf = common::model_section("edges-bsds-small.todm", tod_core::edge_forest::model::TAG);
    // One band admitting every size anywhere: only the limits restrict.
    let bands = [common::open_band(W, H)];
    let mut wr = BundleWriter::new();
    wr.section(tod_core::config::TAG, cb).unwrap();
    wr.section(tod_core::edge_forest::model::TAG, edgf).unwrap();
    wr.section(PRIOR_TAG, size_prior::encode_with_limits(&bands, limits))
        .unwrap();
    wr.finish().unwrap()
}

/// Each layer's proposals on a synthetic test frame.
fn layer_proposals(models: &Models<'_>) -> Vec<Vec<Rect>> {
    let cfg = DetectorConfig::default();
    let rgb = common::synth_test_frame(W as u32, H as u32, 5, 1);
    let mut scratch = vec![0u8; detector::scratch_len(models, &cfg)];
    let mut prob = vec![0u16; W * H];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let mut got = vec![Vec::new(); models.config.layers().len()];
    // Without a regressor the chain ends after the proposals.
    detector::detect(
        models,
        &cfg,
        ImageView::new(&rgb, W, H).unwrap(),
        None,
        &mut scratch,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        &mut |s| {
            if let Stage::LayerProposals { layer, boxes } = s {
                got[*layer] = boxes.iter().map(|p| p.rect()).collect();
            }
        },
    )
    .unwrap();
    got
}

#[test]
fn each_layer_keeps_to_its_limit() {
    let with = bundle(Some(&limits()));
    let without = bundle(None);
    let (mw, mo) = (
        Models::partial(&with).unwrap(),
        Models::partial(&without).unwrap(),
    );
    assert_eq!(mw.prior.layer_limits(), 2);
    let (pw, po) = (layer_proposals(&mw), layer_proposals(&mo));
    let prior = SizePrior::from_bundle(&Bundle::parse(&with).unwrap()).unwrap();
    for k in 0..2 {
        let limit = prior.for_layer(k);
        assert!(pw[k].len() > 5, "layer {k}: {} proposals", pw[k].len());
        for r in &pw[k] {
            assert!(limit.admits(*r), "layer {k}: {r:?} outside its limit");
        }
        // Without limits the same layer proposes boxes its limit would reject.
        let outside = po[k].iter().filter(|r| !limit.admits(**r)).count();
        assert!(outside > 0, "layer {k}: every unlimited box fits the limit");
    }
}

#[test]
fn a_limit_count_other_than_the_layer_count_is_refused() {
    for n in [1, 3] {
        let l: Vec<SizeBand> = limits().into_iter().cycle().take(n).collect();
        let b = bundle(Some(&l));
        assert!(
            matches!(
                Models::partial(&b),
                Err(ModelError::Malformed { tag: PRIOR_TAG, .. })
            ),
            "{n} limits for 2 layers"
        );
    }
    // No limits (version 2 with a zero count, or version 1) is every layer searching alike.
    assert!(Models::partial(&bundle(Some(&[]))).is_ok());
    assert!(Models::partial(&bundle(None)).is_ok());
}
