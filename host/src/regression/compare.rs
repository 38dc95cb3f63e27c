//! The comparison of two `metrics.json` documents of `tod eval` (a stored baseline and this
//! run): identity checks (format version, bundle, benchmark, metric set), one row per metric
//! with its tolerance and verdict, the frames that changed most, and the table as Markdown and
//! JSON (`comparison.md`, `comparison.json`).
//!
//! Metric values are rates in [0, 1]; differences are `now − baseline`; tolerances are
//! absolute. A metric is worse when it moved in its bad direction by more than its tolerance
//! (FPR95: up; every other labelled metric: down); the real-frame statistics have no good
//! direction and fail when they drift by more than their tolerance either way.

use super::frames::{box_agreement, FrameStats, UnlabeledStats};
use crate::metrics::instance::IOU_PERCENT;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use serde_json::{json, Value};
use std::path::Path;

/// Built-in tolerances: (metric pattern, absolute tolerance). `*` matches any text; the most
/// specific matching pattern (most non-`*` characters) wins. Reasons: pixel rates over a few
/// million pixels move by far less than 0.01 from noise, and the chain is deterministic, so
/// 0.01 is a real change; with about ten instances one lost instance moves the overall recall
/// by 0.1 (fails at 0.05) and a band's by up to 0.5 (bands get 0.1); the real frame's mean
/// probability moves by a few 1e-4 for cosmetic changes.
pub const DEFAULT_TOLERANCES: &[(&str, f64)] = &[
    ("tpr_at_fpr.*", 0.01),
    ("ap", 0.01),
    ("fpr95", 0.01),
    ("best_f1", 0.01),
    ("recall_at_1000.*", 0.05),
    ("average_recall", 0.03),
    ("distance_bands.*", 0.1),
    ("real.*.mean_prob", 0.01),
    ("real.*.above_half_fraction", 0.01),
    ("real.*.top10_mean_score", 0.05),
    ("real.*.box_agreement", 0.25),
];

/// Distance bands in table order.
pub const BANDS: [&str; 3] = ["near", "mid", "far"];
/// IoUs of the per-band recall rows (the paper's 0.5 and 0.7).
pub const BAND_IOUS: [&str; 2] = ["0.5", "0.7"];
/// Version of the `comparison.json` layout.
pub const COMPARISON_VERSION: u32 = 1;

/// Which direction of a metric is good.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Better {
    /// Larger is better (rates, AP, recall).
    Higher,
    /// Smaller is better (FPR95).
    Lower,
    /// No good direction: any change beyond the tolerance fails (real-frame statistics).
    Either,
}

/// One metric of a document.
#[derive(Clone, Debug, PartialEq)]
pub struct Metric {
    /// Dotted key, e.g. `tpr_at_fpr.0.005`, `distance_bands.far.average_recall`.
    pub key: String,
    /// Value; none when the document has null (e.g. a band without instances).
    pub value: Option<f64>,
    /// Good direction.
    pub better: Better,
}

fn iou_key(pct: u64) -> String {
    format!("{}", pct as f64 / 100.0)
}

/// The compared metrics of a `metrics.json` document, in table order.
pub fn metrics_of(doc: &Value) -> Vec<Metric> {
    let mut out = Vec::new();
    let mut push = |key: String, v: Option<&Value>, better| {
        out.push(Metric {
            key,
            value: v.and_then(Value::as_f64),
            better,
        })
    };
    if let Some(Value::Object(t)) = doc.get("tpr_at_fpr") {
        let mut keys: Vec<(&String, &Value)> = t.iter().collect();
        keys.sort_by(|a, b| {
            let f = |s: &str| s.parse::<f64>().unwrap_or(f64::MAX);
            f(a.0).total_cmp(&f(b.0))
        });
        for (k, v) in keys {
            push(format!("tpr_at_fpr.{k}"), Some(v), Better::Higher);
        }
    }
    for (k, better) in [
        ("ap", Better::Higher),
        ("fpr95", Better::Lower),
        ("best_f1", Better::Higher),
    ] {
        if let Some(v) = doc.get(k) {
            push(k.into(), Some(v), better);
        }
    }
    let recall = |v: Option<&Value>| -> Vec<(String, Option<Value>)> {
        match v {
            Some(Value::Object(m)) => {
                let mut keys: Vec<(String, Option<Value>)> = m
                    .iter()
                    .map(|(k, v)| (k.clone(), Some(v.clone())))
                    .collect();
                keys.sort_by(|a, b| {
                    let f = |s: &str| s.parse::<f64>().unwrap_or(f64::MAX);
                    f(&a.0).total_cmp(&f(&b.0))
                });
                keys
            }
            _ => IOU_PERCENT.iter().map(|&p| (iou_key(p), None)).collect(),
        }
    };
    for (k, v) in recall(doc.get("recall_at_1000")) {
        push(format!("recall_at_1000.{k}"), v.as_ref(), Better::Higher);
    }
    push(
        "average_recall".into(),
        doc.get("average_recall"),
        Better::Higher,
    );
    for band in BANDS {
        let Some(b) = doc.get("distance_bands").and_then(|d| d.get(band)) else {
            continue;
        };
        let b = Some(b);
        let r = b.and_then(|b| b.get("recall_at_1000"));
        for iou in BAND_IOUS {
            push(
                format!("distance_bands.{band}.recall_at_1000.{iou}"),
                r.and_then(|r| r.get(iou)),
                Better::Higher,
            );
        }
        push(
            format!("distance_bands.{band}.average_recall"),
            b.and_then(|b| b.get("average_recall")),
            Better::Higher,
        );
    }
    for u in unlabeled_of(doc) {
        for (name, v) in [
            ("mean_prob", u.mean_prob),
            ("above_half_fraction", u.above_half_fraction),
            ("top10_mean_score", u.top10_mean_score),
        ] {
            push(
                format!("real.{}.{name}", u.frame),
                Some(&json!(v)),
                Better::Either,
            );
        }
    }
    out
}

/// The `per_frame` section of a document (empty when absent or malformed).
pub fn per_frame_of(doc: &Value) -> Vec<FrameStats> {
    doc.get("per_frame")
        .and_then(|v| serde_json::from_value(v.clone()).ok())
        .unwrap_or_default()
}

/// The `unlabeled` section of a document (empty when absent or malformed).
pub fn unlabeled_of(doc: &Value) -> Vec<UnlabeledStats> {
    doc.get("unlabeled")
        .and_then(|v| serde_json::from_value(v.clone()).ok())
        .unwrap_or_default()
}

fn glob(pattern: &str, text: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    if parts.len() == 1 {
        return pattern == text;
    }
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if !text.starts_with(first) || !text[first.len()..].ends_with(last) {
        return false;
    }
    let mut rest = &text[first.len()..text.len() - last.len()];
    for p in &parts[1..parts.len() - 1] {
        match rest.find(p) {
            Some(i) => rest = &rest[i + p.len()..],
            None => return false,
        }
    }
    true
}

fn most_specific<'a>(rules: impl Iterator<Item = (&'a str, f64)>, key: &str) -> Option<f64> {
    rules
        .filter(|(p, _)| glob(p, key))
        .max_by_key(|(p, _)| p.chars().filter(|&c| c != '*').count())
        .map(|(_, t)| t)
}

/// Tolerances: the file's rules, else `--tolerance`, else [`DEFAULT_TOLERANCES`].
#[derive(Clone, Debug, Default)]
pub struct Tolerances {
    /// `--tolerance`: replaces every built-in default.
    pub global: Option<f64>,
    /// Rules of the TOML file, (pattern, tolerance).
    pub rules: Vec<(String, f64)>,
}

impl Tolerances {
    /// Reads a tolerances file:
    ///
    /// ```toml
    /// default = 0.02              # optional: replaces every built-in default
    /// [tolerance]
    /// ap = 0.02
    /// "distance_bands.far.*" = 0.2
    /// ```
    pub fn load(path: &Path, global: Option<f64>) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let doc: toml::Table = toml::from_str(&text)
            .with_context(|| format!("{}: not a TOML tolerances file", path.display()))?;
        let mut t = Self {
            global,
            rules: Vec::new(),
        };
        for (k, v) in &doc {
            match (k.as_str(), v) {
                ("default", v) => t.global = Some(tol_value(path, k, v)?),
                ("tolerance", toml::Value::Table(rules)) => {
                    for (p, v) in rules {
                        t.rules.push((p.clone(), tol_value(path, p, v)?));
                    }
                }
                _ => bail!(
                    "{}: unknown key `{k}`; expected `default = T` and a `[tolerance]` table",
                    path.display()
                ),
            }
        }
        Ok(t)
    }

    /// The tolerance of `key`.
    pub fn of(&self, key: &str) -> f64 {
        most_specific(self.rules.iter().map(|(p, t)| (p.as_str(), *t)), key)
            .or(self.global)
            .or_else(|| most_specific(DEFAULT_TOLERANCES.iter().copied(), key))
            .unwrap_or(0.0)
    }

    /// Rules that match none of `keys` (typos), as an error.
    pub fn check_rules(&self, keys: &[String]) -> Result<()> {
        let unused: Vec<&str> = self
            .rules
            .iter()
            .filter(|(p, _)| !keys.iter().any(|k| glob(p, k)))
            .map(|(p, _)| p.as_str())
            .collect();
        if !unused.is_empty() {
            bail!(
                "tolerances for unknown metrics: {} (metric names are the first column of comparison.md)",
                unused.join(", ")
            );
        }
        Ok(())
    }
}

fn tol_value(path: &Path, key: &str, v: &toml::Value) -> Result<f64> {
    let t = match v {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => bail!("{}: `{key}` must be a number", path.display()),
    };
    if !(t >= 0.0 && t.is_finite()) {
        bail!(
            "{}: `{key}` = {t}: a tolerance is a finite number >= 0",
            path.display()
        );
    }
    Ok(t)
}

/// Verdict of one metric.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Same value.
    Same,
    /// Moved in the good direction.
    Better,
    /// Moved in the bad direction (or drifted) within the tolerance.
    Within,
    /// Moved in the bad direction by more than the tolerance: fails.
    Worse,
    /// A direction-free statistic moved by more than the tolerance: fails.
    Drift,
    /// The baseline has a value, this run has none: fails.
    Missing,
    /// This run has a value the baseline lacks: not compared.
    New,
    /// Neither has a value (e.g. a band without instances).
    Absent,
}

impl Status {
    /// Whether the row fails the check.
    pub fn fails(self) -> bool {
        matches!(self, Status::Worse | Status::Drift | Status::Missing)
    }

    fn label(self) -> &'static str {
        match self {
            Status::Same => "same",
            Status::Better => "better",
            Status::Within => "within tolerance",
            Status::Worse => "**WORSE**",
            Status::Drift => "**DRIFT**",
            Status::Missing => "**MISSING**",
            Status::New => "new (not compared)",
            Status::Absent => "—",
        }
    }
}

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Metric key.
    pub metric: String,
    /// Good direction.
    pub better: Better,
    /// Baseline value.
    pub baseline: Option<f64>,
    /// This run's value.
    pub now: Option<f64>,
    /// `now − baseline`.
    pub difference: Option<f64>,
    /// Absolute tolerance.
    pub tolerance: f64,
    /// Verdict.
    pub status: Status,
}

/// Differences up to this are float noise, not changes (serde_json's float parsing is not
/// exactly round-trip, so a value read back from a baseline can differ in the last bit).
pub const NOISE: f64 = 1e-9;
const EPS: f64 = NOISE;

/// The verdict of one metric.
pub fn judge(better: Better, base: Option<f64>, now: Option<f64>, tol: f64) -> Status {
    let (b, n) = match (base, now) {
        (None, None) => return Status::Absent,
        (Some(_), None) => return Status::Missing,
        (None, Some(_)) => return Status::New,
        (Some(b), Some(n)) => (b, n),
    };
    let d = n - b;
    if d.abs() <= EPS {
        return Status::Same;
    }
    let bad = match better {
        Better::Higher => -d,
        Better::Lower => d,
        Better::Either => d.abs(),
    };
    if bad > tol + EPS {
        if better == Better::Either {
            Status::Drift
        } else {
            Status::Worse
        }
    } else if bad > 0.0 {
        Status::Within
    } else {
        Status::Better
    }
}

/// How much one frame changed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameChange {
    /// Frame name.
    pub frame: String,
    /// Whether the frame has ground truth.
    pub labelled: bool,
    /// Mean probability on obstacle pixels (labelled) or over the frame (unlabelled):
    /// baseline, now.
    pub mean_prob: (Option<f64>, Option<f64>),
    /// False-positive pixels (labelled: free space; unlabelled: any pixel) at probability
    /// >= 0.5: baseline, now.
    pub fp_pixels: (u64, u64),
    /// Recall at IoU 0.5 (labelled): baseline, now.
    pub recall: (Option<f64>, Option<f64>),
    /// Fraction of the baseline's top boxes that this run's top boxes overlap at IoU >= 0.5.
    pub box_agreement: f64,
    /// Change magnitude used for ranking: `|Δ mean prob| + 10 · |Δ FP fraction| +
    /// |Δ recall| + (1 − box agreement)`.
    pub change: f64,
    /// Side-by-side overlay written for this frame, relative to the report folder.
    pub overlay: Option<String>,
}

fn frame_changes(base: &Value, now: &Value) -> Vec<FrameChange> {
    let mut out = Vec::new();
    let bl = per_frame_of(base);
    for n in per_frame_of(now) {
        let Some(b) = bl.iter().find(|b| b.frame == n.frame) else {
            continue;
        };
        let free = n.free_pixels.max(1) as f64;
        let agree = box_agreement(&b.top_boxes, &n.top_boxes);
        let d = |x: Option<f64>, y: Option<f64>| (y.unwrap_or(0.0) - x.unwrap_or(0.0)).abs();
        let change = d(b.mean_prob_obstacle, n.mean_prob_obstacle)
            + 10.0 * (n.fp_pixels as f64 - b.fp_pixels as f64).abs() / free
            + d(b.recall, n.recall)
            + (1.0 - agree);
        out.push(FrameChange {
            frame: n.frame.clone(),
            labelled: true,
            mean_prob: (b.mean_prob_obstacle, n.mean_prob_obstacle),
            fp_pixels: (b.fp_pixels, n.fp_pixels),
            recall: (b.recall, n.recall),
            box_agreement: agree,
            change,
            overlay: None,
        });
    }
    let bu = unlabeled_of(base);
    for n in unlabeled_of(now) {
        let Some(b) = bu.iter().find(|b| b.frame == n.frame) else {
            continue;
        };
        let agree = box_agreement(&b.top_boxes, &n.top_boxes);
        let change = (n.mean_prob - b.mean_prob).abs()
            + 10.0 * (n.above_half_fraction - b.above_half_fraction).abs()
            + (1.0 - agree);
        out.push(FrameChange {
            frame: n.frame.clone(),
            labelled: false,
            mean_prob: (Some(b.mean_prob), Some(n.mean_prob)),
            fp_pixels: (0, 0),
            recall: (None, None),
            box_agreement: agree,
            change,
            overlay: None,
        });
    }
    out.sort_by(|a, b| b.change.total_cmp(&a.change).then(a.frame.cmp(&b.frame)));
    out
}

/// The whole comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// Layout version of `comparison.json`.
    pub format_version: u32,
    /// Baseline file.
    pub baseline: String,
    /// This run's predictions folder.
    pub predictions: String,
    /// True when no row fails.
    pub passed: bool,
    /// Rows that fail.
    pub failures: usize,
    /// Differences of identity that did not stop the comparison.
    pub warnings: Vec<String>,
    /// One row per metric.
    pub metrics: Vec<Row>,
    /// Every frame in both runs, most changed first.
    pub frames: Vec<FrameChange>,
}

fn get_str<'a>(v: &'a Value, path: &[&str]) -> Option<&'a str> {
    let mut v = v;
    for p in path {
        v = v.get(p)?;
    }
    v.as_str()
}

/// Frames named in a difference list.
const SHOWN: usize = 5;

fn list(items: &[String]) -> String {
    let mut s: Vec<String> = items.iter().take(SHOWN).cloned().collect();
    if items.len() > SHOWN {
        s.push(format!("and {} more", items.len() - SHOWN));
    }
    s.join(", ")
}

/// Checks that `base` and `now` measure the same thing. Errors name everything that differs
/// (format version, split, benchmark, bundle unless `allow_other_bundle`); the returned
/// warnings name differences that do not stop the comparison.
pub fn check_identity(base: &Value, now: &Value, allow_other_bundle: bool) -> Result<Vec<String>> {
    let mine = u64::from(crate::report::FORMAT_VERSION);
    match base.get("format_version").and_then(Value::as_u64) {
        None => bail!("no format_version: not a metrics.json written by `tod eval`"),
        Some(v) if v > mine => bail!(
            "format_version {v} is newer than this tod's {mine}: the baseline was written by a newer tod; \
             update tod or regenerate the baseline"
        ),
        Some(v) if v < mine => bail!(
            "format_version {v} is older than this tod's {mine}: regenerate the baseline"
        ),
        Some(_) => {}
    }
    let mut errors = Vec::new();
    let mut warnings = Vec::new();
    let (bs, ns) = (get_str(base, &["split"]), get_str(now, &["split"]));
    if bs != ns {
        errors.push(format!("split: baseline {bs:?}, this run {ns:?}"));
    }
    // Bundle.
    let (bb, nb) = (
        get_str(base, &["bundle", "sha256"]),
        get_str(now, &["bundle", "sha256"]),
    );
    match (bb, nb) {
        (Some(b), Some(n)) if b != n => {
            let msg = format!(
                "bundle: baseline from {} (SHA-256 {b}), this run from {} (SHA-256 {n})",
                get_str(base, &["bundle", "file"]).unwrap_or("?"),
                get_str(now, &["bundle", "file"]).unwrap_or("?")
            );
            if allow_other_bundle {
                warnings.push(msg + "; compared anyway (--allow-other-bundle)");
            } else {
                errors.push(msg + "; pass --allow-other-bundle to compare two bundles, or regenerate the baseline");
            }
        }
        (Some(b), None) => errors.push(format!(
            "bundle: the baseline names its bundle (SHA-256 {b}), this run does not: pass --bundle FILE.todm"
        )),
        (None, Some(_)) => {
            warnings.push("bundle: the baseline does not name its bundle; not checked".into())
        }
        _ => {}
    }
    // Benchmark.
    let (bn, nn) = (
        get_str(base, &["benchmark", "name"]),
        get_str(now, &["benchmark", "name"]),
    );
    if bn != nn {
        errors.push(format!("benchmark: baseline {bn:?}, this run {nn:?}"));
    }
    let (bf, nf) = (per_frame_of(base), per_frame_of(now));
    if bf.is_empty() {
        warnings.push(
            "the baseline has no per_frame section: frame list not checked, no per-frame view"
                .into(),
        );
        let (a, b) = (base.get("frames"), now.get("frames"));
        if a != b {
            errors.push(format!("frames: baseline {a:?}, this run {b:?}"));
        }
    } else {
        let only_base: Vec<String> = bf
            .iter()
            .filter(|b| !nf.iter().any(|n| n.frame == b.frame))
            .map(|b| b.frame.clone())
            .collect();
        let only_now: Vec<String> = nf
            .iter()
            .filter(|n| !bf.iter().any(|b| b.frame == n.frame))
            .map(|n| n.frame.clone())
            .collect();
        if !only_base.is_empty() {
            errors.push(format!("frames only in the baseline: {}", list(&only_base)));
        }
        if !only_now.is_empty() {
            errors.push(format!("frames only in this run: {}", list(&only_now)));
        }
        let mut differ = Vec::new();
        for n in &nf {
            if let Some(b) = bf.iter().find(|b| b.frame == n.frame) {
                if b.image_crc != n.image_crc {
                    differ.push(format!(
                        "{} image CRC {} → {}",
                        n.frame, b.image_crc, n.image_crc
                    ));
                }
                if b.labels_crc != n.labels_crc {
                    differ.push(format!(
                        "{} labels CRC {} → {}",
                        n.frame, b.labels_crc, n.labels_crc
                    ));
                }
            }
        }
        if !differ.is_empty() {
            errors.push(format!(
                "benchmark frames differ (another seed, config or size?): {}",
                list(&differ)
            ));
        }
    }
    let counts = |d: &Value| -> Vec<Option<u64>> {
        std::iter::once(d.get("instances").and_then(|i| i.get("count")))
            .chain(BANDS.iter().map(|b| {
                d.get("distance_bands")
                    .and_then(|x| x.get(b))
                    .and_then(|x| x.get("instances"))
            }))
            .map(|v| v.and_then(Value::as_u64))
            .collect()
    };
    if counts(base) != counts(now) {
        errors.push(format!(
            "instance counts (all, near, mid, far): baseline {:?}, this run {:?}",
            counts(base),
            counts(now)
        ));
    }
    let (bu, nu) = (unlabeled_of(base), unlabeled_of(now));
    let names = |u: &[UnlabeledStats]| -> Vec<(String, String)> {
        u.iter()
            .map(|x| (x.frame.clone(), x.image_crc.clone()))
            .collect()
    };
    if names(&bu) != names(&nu) {
        errors.push(format!(
            "unlabelled frames (name, image CRC): baseline {:?}, this run {:?}",
            names(&bu),
            names(&nu)
        ));
    }
    if !errors.is_empty() {
        bail!("baseline and run are not comparable: {}", errors.join("; "));
    }
    // Metric set.
    let (bm, nm) = (metrics_of(base), metrics_of(now));
    let only = |a: &[Metric], b: &[Metric]| -> Vec<String> {
        a.iter()
            .filter(|m| !b.iter().any(|x| x.key == m.key))
            .map(|m| m.key.clone())
            .collect()
    };
    let (ob, on) = (only(&bm, &nm), only(&nm, &bm));
    if !ob.is_empty() {
        warnings.push(format!(
            "metric set: {} metrics only in the baseline (counted as missing): {}",
            ob.len(),
            list(&ob)
        ));
    }
    if !on.is_empty() {
        warnings.push(format!(
            "metric set: {} metrics only in this run (not compared): {}",
            on.len(),
            list(&on)
        ));
    }
    let flag = |d: &Value| d.get("instances").and_then(|i| i.get("boxes")).cloned();
    if flag(base) != flag(now) {
        warnings.push(format!(
            "box files: baseline instances.boxes = {:?}, this run {:?}",
            flag(base),
            flag(now)
        ));
    }
    Ok(warnings)
}

/// Compares `now` against `base` (after [`check_identity`]).
pub fn compare(
    base: &Value,
    now: &Value,
    tol: &Tolerances,
    baseline: &str,
    warnings: Vec<String>,
) -> Result<Comparison> {
    let (bm, nm) = (metrics_of(base), metrics_of(now));
    let mut keys: Vec<(String, Better)> = nm.iter().map(|m| (m.key.clone(), m.better)).collect();
    for m in &bm {
        if !keys.iter().any(|(k, _)| *k == m.key) {
            keys.push((m.key.clone(), m.better));
        }
    }
    let mut rows = Vec::new();
    let value = |ms: &[Metric], k: &str| ms.iter().find(|m| m.key == k).and_then(|m| m.value);
    for (k, better) in &keys {
        let (b, n) = (value(&bm, k), value(&nm, k));
        let t = tol.of(k);
        rows.push(Row {
            metric: k.clone(),
            better: *better,
            baseline: b,
            now: n,
            difference: b.zip(n).map(|(b, n)| n - b),
            tolerance: t,
            status: judge(*better, b, n, t),
        });
    }
    // Box agreement of the unlabelled frames: the baseline agrees with itself (1).
    let bu = unlabeled_of(base);
    for n in unlabeled_of(now) {
        if let Some(b) = bu.iter().find(|b| b.frame == n.frame) {
            let k = format!("real.{}.box_agreement", n.frame);
            let a = box_agreement(&b.top_boxes, &n.top_boxes);
            let t = tol.of(&k);
            rows.push(Row {
                metric: k,
                better: Better::Higher,
                baseline: Some(1.0),
                now: Some(a),
                difference: Some(a - 1.0),
                tolerance: t,
                status: judge(Better::Higher, Some(1.0), Some(a), t),
            });
        }
    }
    let all_keys: Vec<String> = rows.iter().map(|r| r.metric.clone()).collect();
    tol.check_rules(&all_keys)?;
    let failures = rows.iter().filter(|r| r.status.fails()).count();
    Ok(Comparison {
        format_version: COMPARISON_VERSION,
        baseline: baseline.to_string(),
        predictions: get_str(now, &["predictions"]).unwrap_or("").to_string(),
        passed: failures == 0,
        failures,
        warnings,
        metrics: rows,
        frames: frame_changes(base, now),
    })
}

fn num(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{x:.4}"))
}

fn signed(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| {
        if x.abs() <= EPS {
            "0".into()
        } else {
            format!("{x:+.4}")
        }
    })
}

impl Comparison {
    /// The verdict line.
    pub fn verdict(&self) -> String {
        if self.passed {
            format!(
                "PASSED: no metric worse than its tolerance ({} metrics compared)",
                self.metrics.len()
            )
        } else {
            let worst: Vec<String> = self
                .metrics
                .iter()
                .filter(|r| r.status.fails())
                .map(|r| r.metric.clone())
                .collect();
            format!(
                "FAILED: {} of {} metrics worse than their tolerance: {}",
                self.failures,
                self.metrics.len(),
                list(&worst)
            )
        }
    }

    /// `comparison.md` (also printed for CI logs).
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# Regression check of {} against {}\n\n**{}**\n\n",
            self.predictions,
            self.baseline,
            self.verdict()
        );
        for w in &self.warnings {
            s += &format!("- warning: {w}\n");
        }
        if !self.warnings.is_empty() {
            s += "\n";
        }
        s += "| metric | better | baseline | now | difference | tolerance | status |\n";
        s += "|---|---|---|---|---|---|---|\n";
        for r in &self.metrics {
            let better = match r.better {
                Better::Higher => "higher",
                Better::Lower => "lower",
                Better::Either => "±",
            };
            s += &format!(
                "| {} | {better} | {} | {} | {} | {} | {} |\n",
                r.metric,
                num(r.baseline),
                num(r.now),
                signed(r.difference),
                r.tolerance,
                r.status.label()
            );
        }
        s += "\n## Frames, most changed first\n\n";
        s += "Mean probability on obstacle pixels (unlabelled frames: over the frame), \
               false-positive pixels (free space at probability >= 0.5), recall at IoU 0.5, \
               share of the baseline's top-20 boxes still found (IoU >= 0.5).\n\n";
        s += "| frame | mean P baseline → now | FP pixels baseline → now | recall baseline → now | box agreement | change | side by side |\n";
        s += "|---|---|---|---|---|---|---|\n";
        for f in &self.frames {
            let fp = if f.labelled {
                format!("{} → {}", f.fp_pixels.0, f.fp_pixels.1)
            } else {
                "—".into()
            };
            s += &format!(
                "| {}{} | {} → {} | {fp} | {} → {} | {:.2} | {:.4} | {} |\n",
                f.frame,
                if f.labelled { "" } else { " (unlabelled)" },
                num(f.mean_prob.0),
                num(f.mean_prob.1),
                num(f.recall.0),
                num(f.recall.1),
                f.box_agreement,
                f.change,
                f.overlay
                    .as_ref()
                    .map_or("—".into(), |p| format!("[{p}]({p})"))
            );
        }
        s
    }

    /// `comparison.json`.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self).context("cannot format comparison.json")? + "\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts() {
        use Better::*;
        assert_eq!(judge(Higher, Some(0.5), Some(0.5), 0.01), Status::Same);
        assert_eq!(judge(Higher, Some(0.5), Some(0.495), 0.01), Status::Within);
        assert_eq!(judge(Higher, Some(0.5), Some(0.48), 0.01), Status::Worse);
        assert_eq!(judge(Higher, Some(0.5), Some(0.9), 0.01), Status::Better);
        // FPR95: lower is better.
        assert_eq!(judge(Lower, Some(0.5), Some(0.48), 0.01), Status::Better);
        assert_eq!(judge(Lower, Some(0.5), Some(0.52), 0.01), Status::Worse);
        assert_eq!(judge(Either, Some(0.5), Some(0.52), 0.01), Status::Drift);
        assert_eq!(judge(Either, Some(0.5), Some(0.48), 0.01), Status::Drift);
        assert_eq!(judge(Higher, Some(0.5), None, 0.01), Status::Missing);
        assert_eq!(judge(Higher, None, Some(0.5), 0.01), Status::New);
        assert_eq!(judge(Higher, None, None, 0.01), Status::Absent);
        // Exactly the tolerance passes.
        assert_eq!(judge(Higher, Some(0.5), Some(0.49), 0.01), Status::Within);
    }

    #[test]
    fn globs_and_specificity() {
        assert!(glob("a.*", "a.b"));
        assert!(glob("real.*.mean_prob", "real.x_y.mean_prob"));
        assert!(!glob("real.*.mean_prob", "real.x.max_prob"));
        assert!(glob("ap", "ap") && !glob("ap", "ap2"));
        let t = Tolerances {
            global: None,
            rules: vec![
                ("distance_bands.*".into(), 0.3),
                ("distance_bands.far.*".into(), 0.4),
            ],
        };
        assert_eq!(t.of("distance_bands.far.average_recall"), 0.4);
        assert_eq!(t.of("distance_bands.mid.average_recall"), 0.3);
        assert_eq!(t.of("ap"), 0.01);
        assert_eq!(t.of("fpr95"), 0.01);
        let g = Tolerances {
            global: Some(0.5),
            rules: vec![],
        };
        assert_eq!(g.of("ap"), 0.5);
        assert!(t.check_rules(&["ap".into()]).is_err());
    }

    fn doc(ap: f64, version: u32) -> Value {
        json!({
            "format_version": version, "split": "test", "frames": 1,
            "tpr_at_fpr": {"0.005": 0.1, "0.01": 0.2, "0.015": 0.3, "0.02": 0.4},
            "ap": ap, "fpr95": 0.5, "best_f1": 0.3,
            "instances": {"count": 2, "boxes": true},
            "recall_at_1000": {"0.5": 1.0, "0.7": 0.5},
            "average_recall": 0.4,
            "distance_bands": {"near": {"instances": 0, "recall_at_1000": {"0.5": null, "0.7": null}, "average_recall": null},
                               "mid": {"instances": 2, "recall_at_1000": {"0.5": 1.0, "0.7": 0.5}, "average_recall": 0.4},
                               "far": {"instances": 0, "recall_at_1000": {"0.5": null, "0.7": null}, "average_recall": null}},
        })
    }

    #[test]
    fn a_worse_ap_fails_and_the_same_passes() {
        let t = Tolerances::default();
        let c = compare(&doc(0.5, 1), &doc(0.5, 1), &t, "b", vec![]).unwrap();
        assert!(c.passed);
        assert!(c
            .metrics
            .iter()
            .all(|r| matches!(r.status, Status::Same | Status::Absent)));
        let c = compare(&doc(0.5, 1), &doc(0.45, 1), &t, "b", vec![]).unwrap();
        assert!(!c.passed);
        assert_eq!(c.failures, 1);
        let md = c.to_markdown();
        assert!(
            md.contains("| ap | higher | 0.5000 | 0.4500 | -0.0500 | 0.01 | **WORSE** |"),
            "{md}"
        );
    }

    #[test]
    fn identity_errors_say_what_differs() {
        let e = check_identity(&doc(0.5, 2), &doc(0.5, 1), false).unwrap_err();
        assert!(format!("{e}").contains("newer"), "{e}");
        let e = check_identity(&json!({}), &doc(0.5, 1), false).unwrap_err();
        assert!(format!("{e}").contains("format_version"), "{e}");
        let mut a = doc(0.5, 1);
        a["bundle"] = json!({"file": "a.todm", "sha256": "aa"});
        let mut b = doc(0.5, 1);
        b["bundle"] = json!({"file": "b.todm", "sha256": "bb"});
        let e = check_identity(&a, &b, false).unwrap_err();
        assert!(format!("{e}").contains("SHA-256 aa"), "{e}");
        let w = check_identity(&a, &b, true).unwrap();
        assert!(w.iter().any(|w| w.contains("bundle")));
        let mut c = doc(0.5, 1);
        c["benchmark"] = json!({"name": "other"});
        let e = check_identity(&doc(0.5, 1), &c, false).unwrap_err();
        assert!(format!("{e}").contains("benchmark"), "{e}");
        // Metric set: a missing key is a warning here and a failing row in the comparison.
        let mut d = doc(0.5, 1);
        d.as_object_mut().unwrap().remove("best_f1");
        let w = check_identity(&doc(0.5, 1), &d, false).unwrap();
        assert!(w.iter().any(|w| w.contains("best_f1")), "{w:?}");
        let c = compare(&doc(0.5, 1), &d, &Tolerances::default(), "b", w).unwrap();
        assert!(!c.passed);
    }
}
