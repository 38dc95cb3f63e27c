//! Synthetic road scenes in the Lost and Found layout.
//!
//! A frame is rendered by ray casting every pixel through a pinhole camera ([`camera`]) into
//! a scene of the road frame: the ground plane with its textures and shadows ([`ground`]), the
//! facades and sky of the roadsides ([`scene`]), and analytic 3-D objects — trees, parked
//! cars and the obstacles to be found ([`obstacles`]) — resolved by a depth buffer; the
//! ego-vehicle hood covers the bottom rows. Sensor effects ([`camera_effects`]) turn the
//! float image into 8-bit RGB; the label maps come with it, and [`labels`] traces them into
//! polygons.
//!
//! Determinism: a frame depends only on (config, seed, split, frame index): its scene comes
//! from `Rng::stream(split seed, scene index)` and its own draws from
//! `Rng::stream(split seed, frame index)`, train and test having separate split seeds. Frames
//! are rendered in parallel, each on one thread, so thread count never changes a byte.

pub mod camera;
pub mod camera_effects;
pub mod config;
pub mod ground;
pub mod labels;
pub mod noise;
pub mod obstacles;
pub mod preview;
pub mod scene;

use crate::dataset::layout::{frame_name, FramePaths, LABEL_FREE};
use crate::rng::{mix64, Rng};
use anyhow::{bail, Context, Result};
use camera::Camera;
use config::SynthConfig;
use ground::{ground_light, Caster};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use obstacles::{normalize, Class, Object3D};
use rayon::prelude::*;
use scene::Scene;
use serde::Serialize;
use std::path::Path;

/// Smallest accepted frame side.
pub const MIN_SIDE: u32 = 32;
/// Largest accepted frame side.
pub const MAX_SIDE: u32 = 8192;
/// Largest accepted frame area (a frame in flight takes about 25 bytes per pixel).
pub const MAX_PIXELS: u64 = 4096 * 4096;

/// Train or test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Training frames.
    Train,
    /// Test frames (scenes disjoint from training).
    Test,
}

impl Split {
    /// Folder name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }

    /// The seed of this split's stream space.
    pub fn seed(self, seed: u64) -> u64 {
        match self {
            Split::Train => mix64(seed ^ 0x7472_6169_6E00_0001),
            Split::Test => mix64(seed ^ 0x7465_7374_0000_0002),
        }
    }
}

/// Which frame: split and index within the split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameId {
    /// Split.
    pub split: Split,
    /// Index within the split.
    pub index: u64,
}

impl FrameId {
    /// Scene number and position within the scene.
    pub fn scene_and_step(&self, cfg: &SynthConfig) -> (u64, u64) {
        let n = u64::from(cfg.frames_per_scene);
        (self.index / n, self.index % n)
    }

    /// Scene folder name, e.g. `synth_test_0001`.
    pub fn scene_name(&self, cfg: &SynthConfig) -> String {
        format!(
            "synth_{}_{:04}",
            self.split.name(),
            self.scene_and_step(cfg).0
        )
    }

    /// Frame name in the Lost and Found pattern.
    pub fn frame_name(&self, cfg: &SynthConfig) -> String {
        let step = self.scene_and_step(cfg).1;
        frame_name(&self.scene_name(cfg), 0, (step * 10) as u32)
    }
}

/// One obstacle as it appears in a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectInfo {
    /// Class.
    pub class: Class,
    /// Instance id in the instance map (1-based).
    pub instance: u16,
    /// Shape description.
    pub shape: &'static str,
    /// Distance along the road from the camera.
    pub distance_m: f64,
    /// Height.
    pub height_m: f64,
    /// Width across the road.
    pub width_m: f64,
    /// Visible pixels.
    pub pixels: usize,
}

/// A rendered frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// 8-bit RGB, row-major.
    pub rgb: Vec<u8>,
    /// Label ids (0 ignore, 1 free road, >= 2 obstacle class).
    pub labels: Vec<u8>,
    /// Instance ids (0 none, k = obstacle k).
    pub instances: Vec<u16>,
    /// Visible obstacles, by instance id.
    pub objects: Vec<ObjectInfo>,
    /// Horizon row.
    pub horizon_row: f64,
}

/// Checks a frame size.
pub fn check_size(width: u32, height: u32) -> Result<()> {
    if !(MIN_SIDE..=MAX_SIDE).contains(&width) || !(MIN_SIDE..=MAX_SIDE).contains(&height) {
        bail!(
            "frame size {width}x{height}: width and height must be {MIN_SIDE}..{MAX_SIDE} pixels"
        );
    }
    if u64::from(width) * u64::from(height) > MAX_PIXELS {
        bail!("frame size {width}x{height}: more than {MAX_PIXELS} pixels");
    }
    if width < height / 2 || height < width / 8 {
        bail!("frame size {width}x{height}: aspect ratio too far from a road camera's 2:1");
    }
    Ok(())
}

/// Row of the top of the ego-vehicle hood at column position `u`.
pub fn hood_row(cfg: &SynthConfig, width: u32, height: u32, u: f64) -> f64 {
    let s = 2.0 * u / width as f64 - 1.0;
    let c = &cfg.camera;
    height as f64 * (c.hood_top_frac + (c.hood_edge_frac - c.hood_top_frac) * s * s)
}

fn clamp_normal(rng: &mut Rng) -> f64 {
    rng.normal().clamp(-3.0, 3.0)
}

/// The camera of a frame.
pub fn frame_camera(
    cfg: &SynthConfig,
    scene: &Scene,
    width: u32,
    height: u32,
    step: u64,
    rng: &mut Rng,
) -> Camera {
    let c = &cfg.camera;
    let f = c.focal_px_at_2048 * width as f64 / 2048.0;
    let h = c.height_m + clamp_normal(rng) * c.height_jitter_m;
    let pitch = (clamp_normal(rng) * c.pitch_jitter_deg).to_radians();
    let yaw = (clamp_normal(rng) * c.yaw_jitter_deg).to_radians();
    let x = scene.ego_x + clamp_normal(rng) * c.lateral_jitter_m;
    let z = step as f64 * cfg.frame_step_m;
    Camera::new(
        f,
        width,
        height,
        c.horizon_row_frac * height as f64,
        [x, h, z],
        yaw,
        pitch,
    )
}

#[inline]
fn haze(c: [f32; 3], sky: [f32; 3], t: f64) -> [f32; 3] {
    let k = (1.0 - (-t / 900.0).exp()) as f32;
    [
        c[0] + (sky[0] - c[0]) * k,
        c[1] + (sky[1] - c[1]) * k,
        c[2] + (sky[2] - c[2]) * k,
    ]
}

/// Renders one frame.
pub fn render_frame(cfg: &SynthConfig, width: u32, height: u32, seed: u64, id: FrameId) -> Frame {
    let split_seed = id.split.seed(seed);
    let (scene_idx, step) = id.scene_and_step(cfg);
    let scene = Scene::new(cfg, &mut Rng::stream(split_seed ^ 0x5C3E_5EED, scene_idx));
    let mut rng = Rng::stream(split_seed, id.index);
    let cam = frame_camera(cfg, &scene, width, height, step, &mut rng);
    let exposure = camera_effects::Exposure::draw(&cfg.effects, &mut rng);
    let (w, h) = (width as usize, height as usize);
    let light = scene.light;

    // Obstacles of this frame, on the free road and visible above the hood.
    let visible = |x: f64, z: f64| match cam.project([x, 0.0, z]) {
        Some((u, v, _)) => {
            u > 0.03 * width as f64
                && u < 0.97 * width as f64
                && v < hood_row(cfg, width, height, u) - 1.0
                && v > cam.horizon_row()
        }
        None => false,
    };
    let mut obs_rng = rng.fork();
    let obstacles = obstacles::place_obstacles(
        &mut obs_rng,
        &cfg.obstacles,
        scene.road_half,
        cam.pos[2],
        scene.asphalt,
        &light,
        &visible,
        &|_, _, _| false,
    );
    let mut casters: Vec<&Caster> = scene.casters.iter().collect();
    for o in &obstacles {
        casters.extend(o.casters.iter());
    }

    let mut img = vec![[0.0f32; 3]; w * h];
    let mut depth = vec![f32::INFINITY; w * h];
    let mut labels = vec![0u8; w * h];
    let mut instances = vec![0u16; w * h];
    let f = cam.f;
    let cam_h = cam.height_m();
    let pos = cam.pos;
    let sun_y = light.sun_dir[1] as f32;
    let mut row_casters: Vec<&Caster> = Vec::with_capacity(casters.len());

    // Background: ground, facades, sky. The tree line's azimuth hardly changes down a
    // column, so it is computed once per column.
    let lines: Vec<f64> = (0..w)
        .map(|u| scene.treeline_at(cam.ray(u as f64 + 0.5, cam.horizon_row())))
        .collect();
    for v in 0..h {
        let vc = v as f64 + 0.5;
        row_casters.clear();
        let ends = [cam.ground_hit(0.5, vc), cam.ground_hit(w as f64 - 0.5, vc)];
        if let [Some(a), Some(b)] = ends {
            let (z0, z1) = (a.1.min(b.1) - 0.5, a.1.max(b.1) + 0.5);
            row_casters.extend(casters.iter().copied().filter(|c| {
                let (lo, hi) = c.z_range();
                hi >= z0 && lo <= z1
            }));
        }
        for (u, &line) in lines.iter().enumerate() {
            let i = v * w + u;
            let d = cam.ray(u as f64 + 0.5, vc);
            let t_ground = if d[1] < 0.0 {
                cam_h / -d[1]
            } else {
                f64::INFINITY
            };
            let mut best = if t_ground < 5000.0 {
                t_ground
            } else {
                f64::INFINITY
            };
            let mut facade = None;
            for si in 0..2 {
                let sign = if si == 0 { -1.0 } else { 1.0 };
                if d[0] * sign <= 1e-9 {
                    continue;
                }
                let t = (sign * scene.sides[si].facade_x - pos[0]) / d[0];
                if t <= 0.0 || t >= best {
                    continue;
                }
                let z = pos[2] + t * d[2];
                let y = pos[1] + t * d[1];
                if let Some(fa) = scene.facade_at(si, z) {
                    if (0.0..=fa.height).contains(&y) {
                        best = t;
                        facade = Some((fa, y, z, t));
                    }
                }
            }
            if let Some((fa, y, z, t)) = facade {
                let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let fp = ((t / f) * len / d[0].abs().max(0.02)).min(100.0) as f32;
                let c = scene.facade_colour(fa, y, z, fp);
                let nx = if d[0] > 0.0 { -1.0 } else { 1.0 };
                let ndl = (nx * light.sun_dir[0]).max(0.0) as f32;
                let base_ao = 1.0 - 0.35 * (-(y as f32) / 0.4).exp();
                let lit = light.ambient * 0.6 * base_ao + light.sun * ndl;
                img[i] = haze([c[0] * lit, c[1] * lit, c[2] * lit], scene.sky_horizon, t);
                depth[i] = t as f32;
            } else if best.is_finite() {
                let t = best;
                let x = pos[0] + t * d[0];
                let z = pos[2] + t * d[2];
                let fpx = (t / f) as f32;
                let fpz = fpx * (t / cam_h).max(1.0) as f32;
                let (c, road) = ground::surface(&scene, x, z, fpx, fpz);
                let (ao, sun_vis) = ground_light(&row_casters, x, z);
                let lit = light.ambient * ao + light.sun * sun_y * sun_vis;
                img[i] = haze([c[0] * lit, c[1] * lit, c[2] * lit], scene.sky_horizon, t);
                depth[i] = t as f32;
                if road {
                    labels[i] = LABEL_FREE;
                }
            } else {
                img[i] = scene.sky(d, line).0;
            }
        }
    }

    // Solid objects: trees, parked cars, obstacles, resolved by depth.
    let sun_vis_at = |o: &Object3D| {
        let sd = light.sun_dir;
        let flat = (sd[0] * sd[0] + sd[2] * sd[2]).sqrt().max(1e-6);
        let reach = 0.5 * (o.bmax[0] - o.bmin[0]).max(o.bmax[2] - o.bmin[2]) + 0.3;
        let x = 0.5 * (o.bmin[0] + o.bmax[0]) + sd[0] / flat * reach;
        let z = 0.5 * (o.bmin[2] + o.bmax[2]) + sd[2] / flat * reach;
        let sun_only: Vec<&Caster> = scene
            .casters
            .iter()
            .filter(|c| c.kind == ground::CasterKind::Sun)
            .collect();
        ground_light(&sun_only, x, z).1
    };
    let mut drawn: Vec<(&Object3D, u16)> = scene
        .objects
        .iter()
        .filter(|o| o.bmax[2] > pos[2] + 0.5 && o.bmin[2] < pos[2] + 400.0)
        .map(|o| (o, 0u16))
        .collect();
    for (k, o) in obstacles.iter().enumerate() {
        drawn.push((&o.object, k as u16 + 1));
    }
    // Front to back, so the depth test rejects hidden pixels before the shape tests.
    let near_depth = |o: &Object3D| {
        let dx = (pos[0] - pos[0].clamp(o.bmin[0], o.bmax[0])).abs();
        let dz = (pos[2] - pos[2].clamp(o.bmin[2], o.bmax[2])).abs();
        dx.hypot(dz)
    };
    drawn.sort_by(|a, b| near_depth(a.0).total_cmp(&near_depth(b.0)));
    for (obj, inst) in drawn {
        let mut umin = f64::INFINITY;
        let mut umax = f64::NEG_INFINITY;
        let mut vmin = f64::INFINITY;
        let mut vmax = f64::NEG_INFINITY;
        let mut behind = false;
        for corner in 0..8 {
            let p = [
                if corner & 1 == 0 {
                    obj.bmin[0]
                } else {
                    obj.bmax[0]
                },
                if corner & 2 == 0 {
                    obj.bmin[1]
                } else {
                    obj.bmax[1]
                },
                if corner & 4 == 0 {
                    obj.bmin[2]
                } else {
                    obj.bmax[2]
                },
            ];
            // Objects reaching beside or behind the camera plane are out of view (the
            // field of view is about +-24 degrees) and would span the whole screen.
            match cam.project(p).filter(|q| q.2 > 0.5) {
                Some((u, v, _)) => {
                    umin = umin.min(u);
                    umax = umax.max(u);
                    vmin = vmin.min(v);
                    vmax = vmax.max(v);
                }
                None => behind = true,
            }
        }
        if behind {
            continue;
        }
        let u0 = umin.floor().max(0.0) as usize;
        let u1 = (umax.ceil().max(0.0) as usize).min(w);
        let v0 = vmin.floor().max(0.0) as usize;
        let v1 = (vmax.ceil().max(0.0) as usize).min(h);
        if u0 >= u1 || v0 >= v1 {
            continue;
        }
        let sun_vis = sun_vis_at(obj);
        for v in v0..v1 {
            for u in u0..u1 {
                let i = v * w + u;
                let d = cam.ray(u as f64 + 0.5, v as f64 + 0.5);
                // Cheap rejection: the ray misses the bounds, or something nearer is drawn.
                match obj.bounds_entry(pos, d) {
                    Some(te) if (te as f32) < depth[i] => {}
                    _ => continue,
                }
                if let Some(hit) = obj.intersect(pos, d) {
                    if (hit.t as f32) < depth[i] {
                        let c = obstacles::shade(obj, &hit, &light, normalize(d), sun_vis);
                        img[i] = haze(c, scene.sky_horizon, hit.t);
                        depth[i] = hit.t as f32;
                        labels[i] = obj.label;
                        instances[i] = inst;
                    }
                }
            }
        }
    }

    // The ego-vehicle hood: dark paint reflecting the sky near its edge.
    for u in 0..w {
        let top = hood_row(cfg, width, height, u as f64 + 0.5);
        let v0 = top.ceil().max(0.0) as usize;
        for v in v0.min(h)..h {
            let i = v * w + u;
            let below = ((v as f64 - top) / (0.04 * height as f64)) as f32;
            let refl = 0.35 * (-below).exp() + 0.04;
            let side = ((u as f32 / w as f32) - 0.5).abs();
            let sky = scene.sky_horizon;
            img[i] = [
                0.05 + sky[0] * refl * (1.0 - side * 0.6),
                0.05 + sky[1] * refl * (1.0 - side * 0.6),
                0.055 + sky[2] * refl * (1.0 - side * 0.6),
            ];
            labels[i] = 0;
            instances[i] = 0;
        }
    }

    // Visible obstacles get consecutive instance ids.
    let mut counts = vec![0usize; obstacles.len() + 1];
    for &k in &instances {
        counts[k as usize] += 1;
    }
    let mut remap = vec![0u16; obstacles.len() + 1];
    let mut objects = Vec::new();
    for (k, o) in obstacles.iter().enumerate() {
        if counts[k + 1] > 0 {
            let id = objects.len() as u16 + 1;
            remap[k + 1] = id;
            objects.push(ObjectInfo {
                class: o.class,
                instance: id,
                shape: o.shape,
                distance_m: o.distance_m,
                height_m: o.height_m,
                width_m: o.width_m,
                pixels: counts[k + 1],
            });
        }
    }
    for k in instances.iter_mut() {
        *k = remap[*k as usize];
    }

    let rgb = camera_effects::apply(&mut img, w, h, &cfg.effects, &exposure);
    Frame {
        width,
        height,
        rgb,
        labels,
        instances,
        objects,
        horizon_row: cam.horizon_row(),
    }
}

/// The polygons file of a frame (Cityscapes-like).
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
pub struct PolygonFile {
    /// Width.
    pub img_width: u32,
    /// Height.
    pub img_height: u32,
    /// Free space first, then obstacles from far to near (drawing order).
    pub objects: Vec<PolygonObject>,
}

/// One polygon of the polygons file.
#[derive(Serialize)]
pub struct PolygonObject {
    /// "free" or the class name.
    pub label: String,
    /// Label id.
    #[serde(rename = "labelId")]
    pub label_id: u8,
    /// Instance id (0 for free space).
    #[serde(rename = "instanceId")]
    pub instance_id: u16,
    /// Vertices on pixel corners.
    pub polygon: Vec<[f64; 2]>,
    /// Distance along the road, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance_m: Option<f64>,
    /// Height, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f64>,
    /// Width across the road, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width_m: Option<f64>,
    /// Shape description.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape: Option<String>,
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// Traces a frame's label maps into its polygons.
pub fn polygons(frame: &Frame) -> PolygonFile {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let free: Vec<bool> = frame.labels.iter().map(|&l| l == LABEL_FREE).collect();
    let mut objects: Vec<PolygonObject> = labels::trace_regions(&free, w, h, 1.0, 1)
        .into_iter()
        .map(|polygon| PolygonObject {
            label: "free".into(),
            label_id: LABEL_FREE,
            instance_id: 0,
            polygon,
            distance_m: None,
            height_m: None,
            width_m: None,
            shape: None,
        })
        .collect();
    let mut order: Vec<&ObjectInfo> = frame.objects.iter().collect();
    order.sort_by(|a, b| b.distance_m.total_cmp(&a.distance_m));
    for o in order {
        // Trace inside the instance's bounding box only.
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for (i, &k) in frame.instances.iter().enumerate() {
            if k == o.instance {
                let (x, y) = (i % w, i / w);
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
        if x0 >= x1 {
            continue;
        }
        let (bw, bh) = (x1 - x0, y1 - y0);
        let mask: Vec<bool> = (0..bw * bh)
            .map(|j| frame.instances[(y0 + j / bw) * w + x0 + j % bw] == o.instance)
            .collect();
        for poly in labels::trace_regions(&mask, bw, bh, 0.5, 1) {
            objects.push(PolygonObject {
                label: o.class.name().into(),
                label_id: o.class.label_id(),
                instance_id: o.instance,
                polygon: poly
                    .into_iter()
                    .map(|p| [p[0] + x0 as f64, p[1] + y0 as f64])
                    .collect(),
                distance_m: Some(round2(o.distance_m)),
                height_m: Some(round2(o.height_m)),
                width_m: Some(round2(o.width_m)),
                shape: Some(o.shape.into()),
            });
        }
    }
    PolygonFile {
        img_width: frame.width,
        img_height: frame.height,
        objects,
    }
}

/// Writes an image as PNG with fast compression, naming the file on failure.
pub fn write_png_fast<P>(path: &Path, img: &ImageBuffer<P, Vec<P::Subpixel>>) -> Result<()>
where
    P: image::Pixel + image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    let file = std::fs::File::create(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    let enc = PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        CompressionType::Fast,
        FilterType::Sub,
    );
    img.write_with_encoder(enc)
        .with_context(|| format!("{}: cannot write PNG", path.display()))
}

/// Writes a frame's four files.
pub fn write_frame(paths: &FramePaths, frame: &Frame) -> Result<()> {
    for p in [&paths.image, &paths.labels] {
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create folder", dir.display()))?;
        }
    }
    let (w, h) = (frame.width, frame.height);
    let rgb = RgbImage::from_raw(w, h, frame.rgb.clone()).context("image buffer size")?;
    write_png_fast(&paths.image, &rgb)?;
    let lab = GrayImage::from_raw(w, h, frame.labels.clone()).context("label buffer size")?;
    write_png_fast(&paths.labels, &lab)?;
    let inst: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(w, h, frame.instances.clone()).context("instance buffer size")?;
    write_png_fast(&paths.instances, &inst)?;
    let json = serde_json::to_string(&polygons(frame)).context("polygons to JSON")?;
    crate::output::write_text(&paths.polygons, &json)
}

/// What [`write_dataset`] wrote.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    /// Frames written.
    pub frames: usize,
    /// Visible obstacles over all frames.
    pub obstacles: usize,
    /// Thumbnails of the first frames (for the preview sheet).
    pub thumbnails: Vec<RgbImage>,
}

/// Job numbers (train frames first, then test) shown on the preview sheet: the first frame
/// of up to four scenes of each split, topped up with other frames.
pub fn preview_jobs(cfg: &SynthConfig, train: usize, test: usize) -> Vec<usize> {
    let fps = cfg.frames_per_scene as usize;
    let half = preview::MAX_FRAMES / 2;
    let mut v: Vec<usize> = (0..train).step_by(fps).take(half).collect();
    v.extend((0..test).step_by(fps).take(half).map(|i| train + i));
    for j in 0..train + test {
        if v.len() >= preview::MAX_FRAMES {
            break;
        }
        if !v.contains(&j) {
            v.push(j);
        }
    }
    v.sort_unstable();
    v
}

/// Renders and writes `train` + `test` frames under `root` (which must be prepared), in
/// parallel over frames, advancing `progress` per frame.
#[allow(clippy::too_many_arguments)]
pub fn write_dataset(
    cfg: &SynthConfig,
    root: &Path,
    train: usize,
    test: usize,
    seed: u64,
    width: u32,
    height: u32,
    progress: &indicatif::ProgressBar,
) -> Result<Summary> {
    check_size(width, height)?;
    let jobs: Vec<FrameId> = (0..train as u64)
        .map(|index| FrameId {
            split: Split::Train,
            index,
        })
        .chain((0..test as u64).map(|index| FrameId {
            split: Split::Test,
            index,
        }))
        .collect();
    // The preview shows the first frames of different scenes of both splits.
    let preview = preview_jobs(cfg, train, test);
    let results: Vec<Result<(usize, Option<RgbImage>)>> = jobs
        .par_iter()
        .enumerate()
        .map(|(j, id)| {
            let frame = render_frame(cfg, width, height, seed, *id);
            let paths = FramePaths::new(
                root,
                id.split.name(),
                &id.scene_name(cfg),
                &id.frame_name(cfg),
            );
            write_frame(&paths, &frame)?;
            progress.inc(1);
            let thumb = preview.contains(&j).then(|| {
                preview::thumbnail(
                    &frame.rgb,
                    &frame.labels,
                    &frame.instances,
                    width as usize,
                    height as usize,
                )
            });
            Ok((frame.objects.len(), thumb))
        })
        .collect();
    let mut s = Summary::default();
    for r in results {
        let (n, thumb) = r?;
        s.frames += 1;
        s.obstacles += n;
        s.thumbnails.extend(thumb);
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: u32 = 256;
    const H: u32 = 128;

    fn frame(i: u64) -> Frame {
        render_frame(
            &SynthConfig::default(),
            W,
            H,
            7,
            FrameId {
                split: Split::Train,
                index: i,
            },
        )
    }

    #[test]
    fn frames_are_deterministic_and_differ_by_index() {
        let a = frame(3);
        let b = frame(3);
        assert_eq!(a.rgb, b.rgb);
        assert_eq!(a.labels, b.labels);
        assert_eq!(a.instances, b.instances);
        assert_ne!(a.rgb, frame(4).rgb);
    }

    #[test]
    fn thread_count_does_not_change_bytes() {
        let render = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                (0..4u64)
                    .into_par_iter()
                    .map(|i| {
                        let f = frame(i);
                        (f.rgb, f.labels, f.instances)
                    })
                    .collect::<Vec<_>>()
            })
        };
        assert!(render(1) == render(2));
    }

    #[test]
    fn test_frames_do_not_depend_on_train_count_and_splits_differ() {
        let cfg = SynthConfig::default();
        let t = render_frame(
            &cfg,
            W,
            H,
            7,
            FrameId {
                split: Split::Test,
                index: 1,
            },
        );
        let r = render_frame(
            &cfg,
            W,
            H,
            7,
            FrameId {
                split: Split::Train,
                index: 1,
            },
        );
        assert_ne!(t.rgb, r.rgb);
        let id = FrameId {
            split: Split::Test,
            index: 5,
        };
        assert_eq!(id.scene_name(&cfg), "synth_test_0001");
        assert_eq!(id.frame_name(&cfg), "synth_test_0001_000000_000010");
    }

    #[test]
    fn labels_are_consistent() {
        let cfg = SynthConfig::default();
        let mut seen = 0;
        for i in 0..12 {
            let f = frame(i);
            let (w, h) = (W as usize, H as usize);
            for p in 0..w * h {
                let (l, k) = (f.labels[p], f.instances[p]);
                assert_eq!(k != 0, l >= 2, "pixel {p}: label {l} instance {k}");
                let (u, v) = (p % w, p / w);
                if (v as f64) + 0.5 < f.horizon_row - 2.0 {
                    assert_eq!(l, 0, "road above the horizon");
                }
                if v as f64 > hood_row(&cfg, W, H, u as f64 + 0.5) + 0.5 {
                    assert_eq!(l, 0, "hood");
                }
            }
            for o in &f.objects {
                seen += 1;
                let px = f.instances.iter().filter(|&&k| k == o.instance).count();
                assert_eq!(px, o.pixels);
                assert!(f
                    .labels
                    .iter()
                    .zip(&f.instances)
                    .all(|(&l, &k)| k != o.instance || l == o.class.label_id()));
                // The ground just below the obstacle is free road, hood or another obstacle.
                for u in 0..w {
                    if let Some(v) = (0..h).rev().find(|&v| f.instances[v * w + u] == o.instance) {
                        if v + 1 < h {
                            let below = f.labels[(v + 1) * w + u];
                            let hood = (v + 1) as f64 + 0.5 > hood_row(&cfg, W, H, u as f64 + 0.5);
                            assert!(
                                below != 0 || hood,
                                "obstacle {} stands on label-0 ground",
                                o.instance
                            );
                        }
                    }
                }
            }
            let ids: Vec<u16> = f.objects.iter().map(|o| o.instance).collect();
            assert_eq!(ids, (1..=f.objects.len() as u16).collect::<Vec<_>>());
        }
        assert!(seen > 5, "too few obstacles: {seen}");
    }

    #[test]
    fn polygons_rasterise_back_to_the_label_map() {
        for i in 0..6 {
            let f = frame(i);
            let (w, h) = (W as usize, H as usize);
            let file = polygons(&f);
            let mut lab = vec![0u8; w * h];
            let mut inst = vec![0u16; w * h];
            for o in &file.objects {
                labels::rasterise(&o.polygon, w, h, |x, y| {
                    lab[y * w + x] = o.label_id;
                    inst[y * w + x] = o.instance_id;
                });
            }
            let free_truth = f.labels.iter().filter(|&&l| l == 1).count();
            let agree = (0..w * h)
                .filter(|&p| (lab[p] == 1) == (f.labels[p] == 1))
                .count();
            assert!(
                (w * h - agree) as f64 <= 0.03 * free_truth as f64 + 10.0,
                "free space differs in {} px",
                w * h - agree
            );
            for o in &f.objects {
                let truth: Vec<usize> = (0..w * h)
                    .filter(|&p| f.instances[p] == o.instance)
                    .collect();
                let hit = truth.iter().filter(|&&p| inst[p] == o.instance).count();
                let drawn = inst.iter().filter(|&&k| k == o.instance).count();
                let union = truth.len() + drawn - hit;
                let iou = hit as f64 / union.max(1) as f64;
                assert!(
                    iou > 0.6 || truth.len() < 6,
                    "instance {} IoU {iou} ({} px)",
                    o.instance,
                    truth.len()
                );
            }
        }
    }

    #[test]
    fn rendered_obstacle_height_matches_f_h_over_z() {
        // A 1 m box at 20 m on the road centre, seen by the LaF camera without jitter.
        let cfg = SynthConfig::default();
        let f = cfg.camera.focal_px_at_2048 / 2.0;
        let cam = Camera::new(f, 1024, 512, 0.39 * 512.0, [0.0, 1.2, 0.0], 0.0, 0.0);
        let obj = Object3D::new(
            vec![obstacles::Prim {
                shape: obstacles::Shape::Cuboid {
                    c: [0.0, 0.5, 20.0],
                    half: [0.5, 0.5, 0.05],
                    yaw: 0.0,
                },
                mat: obstacles::Material {
                    albedo: [0.5; 3],
                    pattern: obstacles::Pattern::Plain,
                    gloss: 0.0,
                },
            }],
            2,
        );
        let u = 512.5;
        let rows: Vec<usize> = (0..512)
            .filter(|&v| obj.intersect(cam.pos, cam.ray(u, v as f64 + 0.5)).is_some())
            .collect();
        let tall = rows.len() as f64;
        let want = f * 1.0 / 19.95;
        assert!((tall - want).abs() <= 1.5, "{tall} px, expected {want}");
        let bottom = *rows.last().unwrap() as f64 + 1.0;
        assert!((bottom - (0.39 * 512.0 + f * 1.2 / 19.95)).abs() <= 1.5);
    }

    #[test]
    fn bad_sizes_are_refused() {
        assert!(check_size(0, 128).is_err());
        assert!(check_size(100_000, 1024).is_err());
        assert!(check_size(2048, 16).is_err());
        assert!(check_size(2048, 1024).is_ok());
    }
}
