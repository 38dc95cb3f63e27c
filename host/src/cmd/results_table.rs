//! `tod results-table`: Markdown tables comparing several `tod eval` reports side by side (the
//! tables of `docs/results.md`): the paper's pixel table (TPR at FPR 0.5 / 1 / 1.5 / 2 %),
//! the modern pixel metrics, box recall at 1000 proposals by IoU with average recall, and
//! recall by distance band; `--compare A,B` adds the largest absolute difference between two
//! runs over every number in the tables (e.g. fixed point against the float reference).

use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `tod results-table`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// A run as NAME=DIR, DIR holding the metrics.json of `tod eval`; repeatable, in table
    /// order.
    #[arg(long = "run", required = true)]
    pub runs: Vec<String>,
    /// Pairs A,B of run names whose largest difference is reported; repeatable.
    #[arg(long)]
    pub compare: Vec<String>,
    /// Markdown file to write (stdout when absent).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing --out.
    #[arg(long)]
    pub force: bool,
}

/// TPR keys of metrics.json, in table order.
const FPR_KEYS: [&str; 4] = ["0.005", "0.01", "0.015", "0.02"];
/// IoU keys of `recall_at_1000`, in table order.
const IOU_KEYS: [&str; 4] = ["0.5", "0.6", "0.7", "0.8"];
/// Distance bands, far first (the paper's interest).
const BANDS: [&str; 3] = ["far", "mid", "near"];

/// Every number of the tables for one run, with its label (same order for every run).
pub fn numbers(m: &Value) -> Vec<(String, Option<f64>)> {
    let mut v = Vec::new();
    for k in FPR_KEYS {
        v.push((format!("TPR@FPR {k}"), m["tpr_at_fpr"][k].as_f64()));
    }
    for k in ["ap", "fpr95", "best_f1"] {
        v.push((k.to_string(), m[k].as_f64()));
    }
    for k in IOU_KEYS {
        v.push((
            format!("recall@1000 IoU {k}"),
            m["recall_at_1000"][k].as_f64(),
        ));
    }
    v.push(("average recall".into(), m["average_recall"].as_f64()));
    for b in BANDS {
        let s = &m["distance_bands"][b];
        v.push((
            format!("{b} recall@1000 IoU 0.5"),
            s["recall_at_1000"]["0.5"].as_f64(),
        ));
        v.push((format!("{b} average recall"), s["average_recall"].as_f64()));
    }
    v
}

fn cell(x: Option<f64>) -> String {
    x.map_or("—".into(), |x| format!("{x:.3}"))
}

/// The tables.
pub fn tables(runs: &[(String, Value)], compare: &[(String, String)]) -> Result<String> {
    let mut md = String::new();
    let frames = |m: &Value| m["frames"].as_u64().unwrap_or(0);
    writeln!(
        md,
        "| method | frames | TPR @ FPR 0.5 % | 1 % | 1.5 % | 2 % | AP | FPR95 | best F1 |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
    for (name, m) in runs {
        let n = numbers(m);
        write!(md, "| {name} | {} ", frames(m))?;
        for (_, x) in &n[..7] {
            write!(md, "| {} ", cell(*x))?;
        }
        writeln!(md, "|")?;
    }
    writeln!(
        md,
        "\n| method | instances | recall @1000, IoU 0.5 | 0.6 | 0.7 | 0.8 | AR @1000 |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    for (name, m) in runs {
        let n = numbers(m);
        write!(
            md,
            "| {name} | {} ",
            m["instances"]["count"].as_u64().unwrap_or(0)
        )?;
        for (_, x) in &n[7..12] {
            write!(md, "| {} ", cell(*x))?;
        }
        writeln!(md, "|")?;
    }
    writeln!(
        md,
        "\n| method | far: instances, recall@1000 IoU 0.5, AR | mid | near |"
    )?;
    writeln!(md, "|---|---|---|---|")?;
    for (name, m) in runs {
        let n = numbers(m);
        write!(md, "| {name} ")?;
        for (i, b) in BANDS.iter().enumerate() {
            let count = m["distance_bands"][b]["instances"].as_u64().unwrap_or(0);
            write!(
                md,
                "| {count}, {}, {} ",
                cell(n[12 + 2 * i].1),
                cell(n[13 + 2 * i].1)
            )?;
        }
        writeln!(md, "|")?;
    }
    for (a, b) in compare {
        let find = |x: &str| {
            runs.iter()
                .find(|(n, _)| n == x)
                .map(|(_, m)| numbers(m))
                .with_context(|| format!("--compare: no run named {x}"))
        };
        let (na, nb) = (find(a)?, find(b)?);
        let mut worst: Option<(String, f64)> = None;
        for ((label, x), (_, y)) in na.iter().zip(&nb) {
            if let (Some(x), Some(y)) = (x, y) {
                let d = (x - y).abs();
                if worst.as_ref().is_none_or(|w| d > w.1) {
                    worst = Some((label.clone(), d));
                }
            }
        }
        match worst {
            Some((label, d)) => writeln!(
                md,
                "\nLargest difference between {a} and {b} over every number above: {d:.4} ({label})."
            )?,
            None => writeln!(md, "\n{a} and {b} share no number to compare.")?,
        }
    }
    Ok(md)
}

/// Runs `tod results-table`.
pub fn run(args: Args) -> Result<()> {
    let mut runs = Vec::new();
    for r in &args.runs {
        let Some((name, dir)) = r.split_once('=') else {
            bail!("--run {r}: expected NAME=DIR");
        };
        let p = PathBuf::from(dir).join("metrics.json");
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("{}: cannot read", p.display()))?;
        let m: Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a metrics.json of tod eval", p.display()))?;
        if m.get("tpr_at_fpr").is_none() {
            bail!(
                "{}: not a metrics.json of tod eval (no tpr_at_fpr)",
                p.display()
            );
        }
        runs.push((name.to_string(), m));
    }
    let mut pairs = Vec::new();
    for c in &args.compare {
        let Some((a, b)) = c.split_once(',') else {
            bail!("--compare {c}: expected A,B");
        };
        pairs.push((a.to_string(), b.to_string()));
    }
    let md = tables(&runs, &pairs)?;
    match &args.out {
        Some(p) => {
            crate::output::check_file_writable(p, args.force)?;
            crate::output::write_text(p, &md)?;
        }
        None => print!("{md}"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn tables_and_the_largest_difference() {
        let m = |ap: f64| {
            json!({"frames": 2, "tpr_at_fpr": {"0.005": 0.5, "0.01": 0.6, "0.015": 0.7, "0.02": 0.8},
                   "ap": ap, "fpr95": 0.1, "best_f1": 0.4,
                   "instances": {"count": 3},
                   "recall_at_1000": {"0.5": 1.0, "0.6": 0.5, "0.7": 0.25, "0.8": 0.0},
                   "average_recall": 0.2, "distance_bands": {}})
        };
        let runs = vec![("A".to_string(), m(0.3)), ("B".to_string(), m(0.31))];
        let md = tables(&runs, &[("A".into(), "B".into())]).unwrap();
        assert!(
            md.contains("| A | 2 | 0.500 | 0.600 | 0.700 | 0.800 | 0.300 | 0.100 | 0.400 |"),
            "{md}"
        );
        assert!(
            md.contains("| B | 3 | 1.000 | 0.500 | 0.250 | 0.000 | 0.200 |"),
            "{md}"
        );
        assert!(
            md.contains("Largest difference between A and B over every number above: 0.0100 (ap)"),
            "{md}"
        );
        assert!(tables(&runs, &[("A".into(), "C".into())]).is_err());
    }
}
