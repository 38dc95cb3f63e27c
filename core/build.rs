//! Build-time tables, computed in f64 on the build machine and written to `OUT_DIR`, so the
//! core does no floating-point work at run time and every target gets the same table.

use std::fmt::Write as _;

/// Entries of the lightness table: the index is the luminance `Y` in the integer scale of
/// `channels::luv`, shifted right by `L_TABLE_SHIFT`; one extra entry lets the last interval
/// interpolate.
const L_TABLE_LEN: usize = 4097;
/// Must equal `channels::luv::Y_SCALE` (255 << 20); `Y_SCALE >> L_TABLE_SHIFT` stays inside
/// the table.
const Y_SCALE: f64 = 255.0 * 1_048_576.0;
const L_TABLE_SHIFT: u32 = 16;
/// Entries of the arctangent table over [0, 1] (1024 intervals plus the end point).
const ATAN_TABLE_LEN: usize = 1025;

fn lightness(y: f64) -> f64 {
    // CIE lightness scaled to [0, 100/270], the range the edge detector's channels use.
    let y0 = (6.0f64 / 29.0).powi(3);
    let l = if y > y0 {
        116.0 * y.cbrt() - 16.0
    } else {
        y * (29.0f64 / 3.0).powi(3)
    };
    l / 270.0
}

fn main() {
    let out = std::env::var("OUT_DIR").expect("OUT_DIR is set by cargo");
    let mut s = String::new();
    s.push_str("/// Lightness `L` in Q0.24 at luminance index `i` (see `channels::luv`).\n");
    let _ = writeln!(s, "pub(crate) static L_TABLE: [u32; {L_TABLE_LEN}] = [");
    for i in 0..L_TABLE_LEN {
        let y = ((i as f64) * f64::from(1u32 << L_TABLE_SHIFT) / Y_SCALE).min(1.5);
        let q = (lightness(y) * 16_777_216.0).round() as u32;
        let _ = write!(s, "{q},");
        if i % 16 == 15 {
            s.push('\n');
        }
    }
    s.push_str("];\n");

    // atan(t) for t = i / 1024, i = 0..=1024, in units of π / 65536 (so atan(1) = 16384).
    s.push_str("/// `atan(i / 1024)` in units of π/65536 (see `channels::gradient`).\n");
    let _ = writeln!(
        s,
        "pub(crate) static ATAN_TABLE: [u16; {}] = [",
        ATAN_TABLE_LEN
    );
    for i in 0..ATAN_TABLE_LEN {
        let t = i as f64 / (ATAN_TABLE_LEN - 1) as f64;
        let q = (t.atan() / std::f64::consts::PI * 65536.0).round() as u16;
        let _ = write!(s, "{q},");
        if i % 16 == 15 {
            s.push('\n');
        }
    }
    s.push_str("];\n");
    std::fs::write(std::path::Path::new(&out).join("tables.rs"), s).expect("write table");
    println!("cargo:rerun-if-changed=build.rs");
}
