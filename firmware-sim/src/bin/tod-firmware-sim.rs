//! `tod-firmware-sim --frames DIR --out DIR [--model small|full] [--scene WxH] [--raw-out DIR]`
//!
//! The firmware frame loop as a std program: every PNG of `--frames` (sorted by name; or one
//! procedural `--scene` frame) goes through `FrameLoop::step` on buffers allocated once at
//! start-up, under a global allocator that aborts on any allocation inside the loop. Writes
//! `<name>_overlay.png`, `<name>_message.bin` per frame and `frames.log` (one `log` line per
//! frame: latency, stage times, scratch high-water mark; then the frame's `hash` lines).
//! `--raw-out DIR` also writes each input frame as raw RGB (how `frames/m4-160x120.rgb` was
//! made).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tod_firmware_sim::core_crate::bundle::Bundle;
use tod_firmware_sim::core_crate::edge_forest::model::EdgeForestModel;
use tod_firmware_sim::core_crate::ImageView;
use tod_firmware_sim::frame_loop::FrameLoop;
use tod_firmware_sim::host::{self, GuardedAlloc, WallClock};
use tod_firmware_sim::message::{MAX_MESSAGE_LEN, SYNTH_CAMERA};

#[global_allocator]
static ALLOC: GuardedAlloc = GuardedAlloc;

static SMALL: &[u8] = include_bytes!("../../../models/edges-bsds-small.todm");
static FULL: &[u8] = include_bytes!("../../../models/edges-bsds.todm");

struct Args {
    frames: Option<PathBuf>,
    scene: Option<(usize, usize)>,
    out: PathBuf,
    model: &'static [u8],
    raw_out: Option<PathBuf>,
}

fn usage() -> String {
    "usage: tod-firmware-sim (--frames DIR | --scene WxH) --out DIR [--model small|full] [--raw-out DIR]".into()
}

fn parse_args() -> Result<Args, String> {
    let mut a = std::env::args().skip(1);
    let (mut frames, mut scene, mut out, mut model, mut raw_out) = (None, None, None, FULL, None);
    while let Some(k) = a.next() {
        let mut v = || {
            a.next()
                .ok_or_else(|| format!("{k} needs a value\n{}", usage()))
        };
        match k.as_str() {
            "--frames" => frames = Some(PathBuf::from(v()?)),
            "--out" => out = Some(PathBuf::from(v()?)),
            "--raw-out" => raw_out = Some(PathBuf::from(v()?)),
            "--model" => {
                model = match v()?.as_str() {
                    "small" => SMALL,
                    "full" => FULL,
                    m => return Err(format!("--model {m}: expected small or full")),
                }
            }
            "--scene" => {
                let s = v()?;
                let (w, h) = s.split_once('x').ok_or("--scene expects WxH")?;
                let p = |t: &str| t.parse::<usize>().map_err(|e| format!("--scene {s}: {e}"));
                scene = Some((p(w)?, p(h)?));
            }
            "-h" | "--help" => return Err(usage()),
            _ => return Err(format!("unknown argument {k}\n{}", usage())),
        }
    }
    let out = out.ok_or_else(usage)?;
    if frames.is_some() == scene.is_some() {
        return Err(usage());
    }
    Ok(Args {
        frames,
        scene,
        out,
        model,
        raw_out,
    })
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    // Start-up: list the frames, size every buffer for the largest, parse the model.
    let mut inputs: Vec<(String, PathBuf)> = Vec::new();
    let mut most = (0, 0);
    if let Some(dir) = &args.frames {
        let rd = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut paths: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        paths.sort();
        for p in paths {
            let (w, h) =
                image::image_dimensions(&p).map_err(|e| format!("{}: {e}", p.display()))?;
            most = (most.0.max(w as usize * h as usize), 0);
            let stem = p
                .file_stem()
                .map_or("frame".into(), |s| s.to_string_lossy().into_owned());
            inputs.push((stem, p));
        }
        if inputs.is_empty() {
            return Err(format!("{}: no PNG frames", dir.display()));
        }
    }
    if let Some((w, h)) = args.scene {
        inputs.push((format!("scene_{w}x{h}"), PathBuf::new()));
        most = (w * h, 0);
    }
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let bundle = Bundle::parse(args.model).map_err(|e| format!("embedded model: {e}"))?;
    let model =
        EdgeForestModel::from_bundle(&bundle).map_err(|e| format!("embedded model: {e}"))?;
    let mut fl = FrameLoop::new(model, SYNTH_CAMERA);
    // Scratch for the largest frame: scratch_len grows with the pixel count and both sides;
    // size it for every listed frame.
    let mut scratch_len = 0;
    let mut sizes = Vec::new();
    for (_, p) in &inputs {
        let (w, h) = match args.scene {
            Some(s) => s,
            None => {
                let (w, h) =
                    image::image_dimensions(p).map_err(|e| format!("{}: {e}", p.display()))?;
                (w as usize, h as usize)
            }
        };
        scratch_len = scratch_len.max(FrameLoop::scratch_len(&fl.config, w, h));
        sizes.push((w, h));
    }
    let mut scratch = vec![0u8; scratch_len];
    let mut camera = vec![[0u8; 3]; most.0];
    let mut framebuffer = vec![[0u8; 3]; most.0];
    let mut message = [0u8; MAX_MESSAGE_LEN];
    let mut clock = WallClock::default();
    let mut log_text = String::new();
    let _ = writeln!(
        log_text,
        "start scratch_len={scratch_len} frames={}",
        inputs.len()
    );

    for ((stem, path), &(w, h)) in inputs.iter().zip(&sizes) {
        // Camera (outside the guard: PNG decoding stands in for the sensor's DMA).
        let n = w * h;
        if let Some((sw, sh)) = args.scene {
            tod_firmware_sim::scene::draw(sw, sh, tod_firmware_sim::SCENE_SEED, &mut camera);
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
