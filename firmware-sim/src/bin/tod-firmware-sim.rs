//! `tod-firmware-sim (--frames DIR | --scene) --out DIR [--model FILE.todm] [--profile m4|aarch64] [--raw-out DIR]`
//!
//! The firmware frame loop as a std program: every PNG of `--frames` (sorted by name, each of
//! the bundle's frame size; or one procedural `--scene` frame of that size) goes through
//! `FrameLoop::step` on buffers allocated once at start-up, under a global allocator that
//! aborts on any allocation inside the loop. The bundle is `--model` (default: the Cortex-M4
//! build's `firmware-sim/models/m4-160x120.todm`, embedded); the detector settings are the
//! `--profile`'s (default `m4` = `firmware::m4_config`, `aarch64` = the defaults). Writes
//! `<name>_overlay.png`, `<name>_message.bin` per frame and `frames.log` (one `log` line per
//! frame: latency, stage times, scratch high-water mark; then the frame's `hash` lines).
//! `--raw-out DIR` also writes each input frame as raw RGB (how `frames/m4-160x120.rgb` was
//! made).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tod_firmware_sim::core_crate::detector::{DetectorConfig, Models};
use tod_firmware_sim::core_crate::ImageView;
use tod_firmware_sim::firmware;
use tod_firmware_sim::frame_loop::FrameLoop;
use tod_firmware_sim::host::{self, GuardedAlloc, WallClock};
use tod_firmware_sim::message::MAX_MESSAGE_LEN;

#[global_allocator]
static ALLOC: GuardedAlloc = GuardedAlloc;

static M4_BUNDLE: &[u8] = include_bytes!("../../models/m4-160x120.todm");

struct Args {
    frames: Option<PathBuf>,
    scene: bool,
    out: PathBuf,
    model: Option<PathBuf>,
    config: DetectorConfig,
    raw_out: Option<PathBuf>,
}

fn usage() -> String {
    "usage: tod-firmware-sim (--frames DIR | --scene) --out DIR [--model FILE.todm] [--profile m4|aarch64] [--raw-out DIR]".into()
}

fn parse_args() -> Result<Args, String> {
    let mut a = std::env::args().skip(1);
    let (mut frames, mut scene, mut out, mut model, mut raw_out) = (None, false, None, None, None);
    let mut config = firmware::m4_config();
    while let Some(k) = a.next() {
        if k == "--scene" {
            scene = true;
            continue;
        }
        let mut v = || {
            a.next()
                .ok_or_else(|| format!("{k} needs a value\n{}", usage()))
        };
        match k.as_str() {
            "--frames" => frames = Some(PathBuf::from(v()?)),
            "--out" => out = Some(PathBuf::from(v()?)),
            "--raw-out" => raw_out = Some(PathBuf::from(v()?)),
            "--model" => model = Some(PathBuf::from(v()?)),
            "--profile" => {
                config = match v()?.as_str() {
                    "m4" => firmware::m4_config(),
                    "aarch64" => firmware::aarch64_config(),
                    p => return Err(format!("--profile {p}: expected m4 or aarch64")),
                }
            }
            "-h" | "--help" => return Err(usage()),
            _ => return Err(format!("unknown argument {k}\n{}", usage())),
        }
    }
    let out = out.ok_or_else(usage)?;
    if frames.is_some() == scene {
        return Err(usage());
    }
    Ok(Args {
        frames,
        scene,
        out,
        model,
        config,
        raw_out,
    })
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    // Start-up: read and parse the bundle, list the frames, size every buffer.
    let owned;
    let (bytes, name): (&[u8], String) = match &args.model {
        Some(p) => {
            owned = std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()))?;
            (&owned, p.display().to_string())
        }
        None => (M4_BUNDLE, "embedded m4-160x120.todm".into()),
    };
    let models = Models::from_bundle(bytes).map_err(|e| format!("{name}: {e}"))?;
    let mut fl = FrameLoop::new(models, args.config);
    let (w, h) = fl.frame_size();
    let mut inputs: Vec<(String, PathBuf)> = Vec::new();
    if let Some(dir) = &args.frames {
        let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut paths: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        paths.sort();
        for p in paths {
            let (pw, ph) =
                image::image_dimensions(&p).map_err(|e| format!("{}: {e}", p.display()))?;
            if (pw as usize, ph as usize) != (w, h) {
                return Err(format!(
                    "{}: {pw}x{ph}, but {name} is for {w}x{h} frames",
                    p.display()
                ));
            }
            let stem = p
                .file_stem()
                .map_or("frame".into(), |s| s.to_string_lossy().into_owned());
            inputs.push((stem, p));
        }
        if inputs.is_empty() {
            return Err(format!("{}: no PNG frames", dir.display()));
        }
    }
    if args.scene {
        inputs.push((format!("scene_{w}x{h}"), PathBuf::new()));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let scratch_len = fl.scratch_len();
    let mut scratch = vec![0u8; scratch_len];
    let mut camera = vec![[0u8; 3]; w * h];
    let mut framebuffer = vec![[0u8; 3]; w * h];
    let mut message = [0u8; MAX_MESSAGE_LEN];
    let mut clock = WallClock::default();
    let mut log_text = String::new();
    let _ = writeln!(
        log_text,
        "start bundle={name} frame={w}x{h} scratch_len={scratch_len} frames={}",
        inputs.len()
    );

    for (stem, path) in &inputs {
        // Camera (outside the guard: PNG decoding stands in for the sensor's DMA).
        let n = w * h;
        if args.scene {
            tod_firmware_sim::scene::draw(w, h, tod_firmware_sim::SCENE_SEED, &mut camera);
        } else {
            let img = image::open(path)
                .map_err(|e| format!("{}: {e}", path.display()))?
                .into_rgb8();
            for (d, s) in camera.iter_mut().zip(img.as_raw().chunks_exact(3)) {
                *d = [s[0], s[1], s[2]];
            }
        }
        if let Some(dir) = &args.raw_out {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            let f = dir.join(format!("{stem}-{w}x{h}.rgb"));
            std::fs::write(&f, camera[..n].as_flattened())
                .map_err(|e| format!("{}: {e}", f.display()))?;
        }
        let frame = ImageView::new(&camera[..n], w, h).map_err(|e| format!("{stem}: {e}"))?;
        // The frame loop proper: no allocation allowed.
        let log = host::armed(|| {
            fl.step(
                frame,
                &mut scratch,
                &mut framebuffer,
                &mut message,
                &mut clock,
            )
        })
        .map_err(|e| format!("{stem}: {e}"))?;
        // Display link and log (outside the guard).
        let mut line = String::new();
        let _ = log.write_log(&mut line);
        let _ = write!(log_text, "log {line}");
        let _ = log.write_golden(&mut log_text);
        print!("{stem}: {line}");
        let png = out_path(&args.out, stem, "overlay.png");
        image::save_buffer(
            &png,
            framebuffer[..n].as_flattened(),
            w as u32,
            h as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| format!("{}: {e}", png.display()))?;
        let bin = out_path(&args.out, stem, "message.bin");
        std::fs::write(&bin, &message[..log.message_len])
            .map_err(|e| format!("{}: {e}", bin.display()))?;
    }
    let f = args.out.join("frames.log");
    std::fs::write(&f, log_text).map_err(|e| format!("{}: {e}", f.display()))?;
    Ok(())
}

fn out_path(dir: &Path, stem: &str, suffix: &str) -> PathBuf {
    dir.join(format!("{stem}_{suffix}"))
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tod-firmware-sim: {e}");
            ExitCode::FAILURE
        }
    }
}
