//! 3-D objects on the road plane: the obstacles to be found (crates, cylinders, balls, flat
//! rocks, toys) and the solid parts of the surroundings (parked cars, tree trunks and crowns),
//! all built from a few analytic primitives that are ray-cast per pixel.
//!
//! Takes: the scene's light and asphalt colour, the frame's random stream. Gives: objects in
//! the road frame (metres) with a label id, their ray intersections, their shading (Lambert
//! with a sun direction and a sky term) and the ground shadows they cast.

use super::camera::Vec3;
use super::config::ObstacleConfig;
use super::ground::Caster;
use super::noise;
use crate::dataset::layout::LABEL_IGNORE;
use crate::rng::Rng;

/// Obstacle classes and their label ids (documented in docs/synth.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Crates, cardboard boxes, blocks.
    Crate = 2,
    /// Upright or lying cylinders: buckets, cans, pipes, logs.
    Cylinder = 3,
    /// Balls.
    Ball = 4,
    /// Flat irregular rocks and lumps.
    Rock = 5,
    /// Small toy-like composites (toy cars, figures).
    Toy = 6,
}

impl Class {
    /// All classes in label-id order.
    pub const ALL: [Class; 5] = [
        Class::Crate,
        Class::Cylinder,
        Class::Ball,
        Class::Rock,
        Class::Toy,
    ];

    /// Label id in the label map.
    pub fn label_id(self) -> u8 {
        self as u8
    }

    /// Name in the polygons file.
    pub fn name(self) -> &'static str {
        match self {
            Class::Crate => "crate",
            Class::Cylinder => "cylinder",
            Class::Ball => "ball",
            Class::Rock => "rock",
            Class::Toy => "toy",
        }
    }
}

/// Surface pattern of a primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// Uniform colour.
    Plain,
    /// Horizontal grooves every `period` metres and darker edges (plastic crates).
    Slats(f32),
    /// A lighter tape band over the top and down the sides (cardboard boxes).
    Tape,
    /// Fine mottling (stone, worn plastic), contrast given.
    Speckle(f32),
    /// Foliage: ragged silhouette and leafy colour noise, with a seed.
    Foliage(u32),
    /// Glass: dark, reflecting the sky.
    Glass,
}

/// Material of a primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Albedo (display space, lit by a unit light).
    pub albedo: [f32; 3],
    /// Surface pattern.
    pub pattern: Pattern,
    /// Strength of the specular highlight (plastic, paint).
    pub gloss: f32,
}

/// Analytic shapes; positions in the road frame, `yaw` about the vertical.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Box.
    Cuboid {
        /// Centre.
        c: Vec3,
        /// Half extents (x, y, z) before yaw.
        half: Vec3,
        /// Yaw about the vertical.
        yaw: f64,
    },
    /// Cylinder, upright (axis y) or lying (axis x before yaw).
    Cylinder {
        /// Centre.
        c: Vec3,
        /// Radius.
        r: f64,
        /// Half the axis length.
        half_len: f64,
        /// Axis horizontal.
        lying: bool,
        /// Yaw about the vertical.
        yaw: f64,
    },
    /// Ellipsoid (a sphere when all radii are equal).
    Ellipsoid {
        /// Centre.
        c: Vec3,
        /// Radii (x, y, z) before yaw.
        radii: Vec3,
        /// Yaw about the vertical.
        yaw: f64,
    },
}

/// One primitive of an object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prim {
    /// Geometry.
    pub shape: Shape,
    /// Appearance.
    pub mat: Material,
}

/// A solid object: primitives, bounds, label.
#[derive(Clone, Debug, PartialEq)]
pub struct Object3D {
    /// Primitives; the nearest hit among them is what the camera sees.
    pub prims: Vec<Prim>,
    /// Axis-aligned bounds in the road frame.
    pub bmin: Vec3,
    /// Axis-aligned bounds in the road frame.
    pub bmax: Vec3,
    /// Label id of its pixels (0 for surroundings, the class id for obstacles).
    pub label: u8,
}

/// A ray hit on a primitive.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Ray parameter (camera depth).
    pub t: f64,
    /// Unit normal in the road frame.
    pub n: Vec3,
    /// Hit point in the primitive's own frame (for patterns).
    pub local: Vec3,
    /// Half extents of the primitive (for patterns).
    pub size: Vec3,
    /// Index of the primitive.
    pub prim: usize,
}

#[inline]
fn rot_y(v: Vec3, yaw: f64) -> Vec3 {
    if yaw == 0.0 {
        return v;
    }
    let (s, c) = yaw.sin_cos();
    [v[0] * c - v[2] * s, v[1], v[0] * s + v[2] * c]
}

#[inline]
fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Normalised vector.
#[inline]
pub fn normalize(v: Vec3) -> Vec3 {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-12);
    [v[0] / l, v[1] / l, v[2] / l]
}

#[inline]
fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Shape {
    /// Nearest intersection beyond `t_min`: (t, normal, local point, half size).
    pub fn intersect(&self, o: Vec3, d: Vec3, t_min: f64) -> Option<(f64, Vec3, Vec3, Vec3)> {
        match *self {
            Shape::Cuboid { c, half, yaw } => {
                let lo = rot_y(sub(o, c), -yaw);
                let ld = rot_y(d, -yaw);
                let mut t0 = t_min;
                let mut t1 = f64::INFINITY;
                let mut axis = 0;
                let mut sign = 1.0;
                for k in 0..3 {
                    if ld[k].abs() < 1e-12 {
                        if lo[k].abs() > half[k] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[k];
                    let mut a = (-half[k] - lo[k]) * inv;
                    let mut b = (half[k] - lo[k]) * inv;
                    let mut s = -1.0;
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                        s = 1.0;
                    }
                    if a > t0 {
                        t0 = a;
                        axis = k;
                        sign = s;
                    }
                    t1 = t1.min(b);
                    if t0 > t1 {
                        return None;
                    }
                }
                if t0 <= t_min {
                    return None;
                }
                let mut n = [0.0; 3];
                n[axis] = sign;
                let lp = [lo[0] + t0 * ld[0], lo[1] + t0 * ld[1], lo[2] + t0 * ld[2]];
                Some((t0, rot_y(n, yaw), lp, half))
            }
            Shape::Cylinder {
                c,
                r,
                half_len,
                lying,
                yaw,
            } => {
                let mut lo = rot_y(sub(o, c), -yaw);
                let mut ld = rot_y(d, -yaw);
                if lying {
                    lo.swap(0, 1);
                    ld.swap(0, 1);
                }
                let mut best: Option<(f64, Vec3)> = None;
                let a = ld[0] * ld[0] + ld[2] * ld[2];
                if a > 1e-12 {
                    let b = lo[0] * ld[0] + lo[2] * ld[2];
                    let cc = lo[0] * lo[0] + lo[2] * lo[2] - r * r;
                    let disc = b * b - a * cc;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let y = lo[1] + t * ld[1];
                        if t > t_min && y.abs() <= half_len {
                            best =
                                Some((t, [(lo[0] + t * ld[0]) / r, 0.0, (lo[2] + t * ld[2]) / r]));
                        }
                    }
                }
                if ld[1].abs() > 1e-12 {
                    for cap in [half_len, -half_len] {
                        let t = (cap - lo[1]) / ld[1];
                        let x = lo[0] + t * ld[0];
                        let z = lo[2] + t * ld[2];
                        if t > t_min && x * x + z * z <= r * r && best.is_none_or(|b| t < b.0) {
                            best = Some((t, [0.0, cap.signum(), 0.0]));
                        }
                    }
                }
                let (t, mut n) = best?;
                let mut lp = [lo[0] + t * ld[0], lo[1] + t * ld[1], lo[2] + t * ld[2]];
                if lying {
                    n.swap(0, 1);
                    lp.swap(0, 1);
                }
                let size = if lying {
                    [half_len, r, r]
                } else {
                    [r, half_len, r]
                };
                Some((t, rot_y(n, yaw), lp, size))
            }
            Shape::Ellipsoid { c, radii, yaw } => {
                let lo = rot_y(sub(o, c), -yaw);
                let ld = rot_y(d, -yaw);
                let so = [lo[0] / radii[0], lo[1] / radii[1], lo[2] / radii[2]];
                let sd = [ld[0] / radii[0], ld[1] / radii[1], ld[2] / radii[2]];
                let a = dot(sd, sd);
                let b = dot(so, sd);
                let cc = dot(so, so) - 1.0;
                let disc = b * b - a * cc;
                if disc < 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / a;
                if t <= t_min {
                    return None;
                }
                let lp = [lo[0] + t * ld[0], lo[1] + t * ld[1], lo[2] + t * ld[2]];
                let n = normalize([
                    lp[0] / (radii[0] * radii[0]),
                    lp[1] / (radii[1] * radii[1]),
                    lp[2] / (radii[2] * radii[2]),
                ]);
                Some((t, rot_y(n, yaw), lp, radii))
            }
        }
    }

    /// Conservative axis-aligned bounds.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let (c, e) = match *self {
            Shape::Cuboid { c, half, .. } => {
                let r = (half[0] * half[0] + half[2] * half[2]).sqrt();
                (c, [r, half[1], r])
            }
            Shape::Cylinder {
                c,
                r,
                half_len,
                lying,
                ..
            } => {
                if lying {
                    let h = (half_len * half_len + r * r).sqrt();
                    (c, [h, r, h])
                } else {
                    (c, [r, half_len, r])
                }
            }
            Shape::Ellipsoid { c, radii, .. } => {
                let h = radii[0].max(radii[2]);
                (c, [h, radii[1], h])
            }
        };
        (
            [c[0] - e[0], c[1] - e[1], c[2] - e[2]],
            [c[0] + e[0], c[1] + e[1], c[2] + e[2]],
        )
    }
}

impl Object3D {
    /// An object from its primitives.
    pub fn new(prims: Vec<Prim>, label: u8) -> Self {
        let mut bmin = [f64::INFINITY; 3];
        let mut bmax = [f64::NEG_INFINITY; 3];
        for p in &prims {
            let (lo, hi) = p.shape.bounds();
            for k in 0..3 {
                bmin[k] = bmin[k].min(lo[k]);
                bmax[k] = bmax[k].max(hi[k]);
            }
        }
        Self {
            prims,
            bmin,
            bmax,
            label,
        }
    }

    /// Ray parameter where the ray `o + t d` enters the bounds, or `None` if it misses them.
    #[inline]
    pub fn bounds_entry(&self, o: Vec3, d: Vec3) -> Option<f64> {
        let mut t0 = 0.0f64;
        let mut t1 = f64::INFINITY;
        for k in 0..3 {
            if d[k].abs() < 1e-12 {
                if o[k] < self.bmin[k] || o[k] > self.bmax[k] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d[k];
            let (a, b) = ((self.bmin[k] - o[k]) * inv, (self.bmax[k] - o[k]) * inv);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return None;
            }
        }
        Some(t0)
    }

    /// Nearest hit of the ray `o + t d`, accepting foliage only where its ragged silhouette
    /// is solid.
    pub fn intersect(&self, o: Vec3, d: Vec3) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (i, p) in self.prims.iter().enumerate() {
            if let Some((t, n, local, size)) = p.shape.intersect(o, d, 1e-3) {
                if best.is_some_and(|b| b.t <= t) {
                    continue;
                }
                if let Pattern::Foliage(seed) = p.mat.pattern {
                    // Ragged crown: the silhouette radius varies with the direction of the
                    // surface point seen from the crown centre.
                    let ln = [local[0] / size[0], local[1] / size[1], local[2] / size[2]];
                    let ragged = noise::value(
                        (ln[0] * 3.0 + 5.0) as f32,
                        (ln[1] * 3.0 + ln[2] * 2.0 + 5.0) as f32,
                        seed,
                    );
                    let fine = noise::value(
                        (ln[0] * 11.0 + 3.0) as f32,
                        (ln[1] * 11.0 - ln[2] * 7.0 + 3.0) as f32,
                        seed ^ 0x3C,
                    );
                    let facing = -dot(n, normalize(d));
                    if (facing as f32) < 0.25 + 0.3 * ragged + 0.2 * fine {
                        continue;
                    }
                }
                best = Some(Hit {
                    t,
                    n,
                    local,
                    size,
                    prim: i,
                });
            }
        }
        best
    }
}

/// The light of a scene.
#[derive(Clone, Copy, Debug)]
pub struct Light {
    /// Unit vector towards the sun (road frame).
    pub sun_dir: Vec3,
    /// Direct light on a surface facing the sun.
    pub sun: f32,
    /// Diffuse sky light on an upward surface.
    pub ambient: f32,
    /// Sky colour near the horizon (reflections in glass).
    pub sky: [f32; 3],
}

/// Colour of a hit: albedo and pattern, lit by the sun (unless `in_shadow`) and the sky.
pub fn shade(obj: &Object3D, hit: &Hit, light: &Light, view: Vec3, sun_vis: f32) -> [f32; 3] {
    let m = obj.prims[hit.prim].mat;
    let n = hit.n;
    let lp = hit.local;
    let sz = hit.size;
    let mut alb = m.albedo;
    let mut k = 1.0f32;
    match m.pattern {
        Pattern::Plain => {}
        Pattern::Slats(period) => {
            // Grooves on the sides, darker rims at the box edges.
            let y = (lp[1] + sz[1]) as f32;
            if n[1].abs() < 0.5 {
                let g = (y / period).fract();
                if g < 0.18 {
                    k *= 0.72;
                }
            }
            let ex = (sz[0] - lp[0].abs())
                .min(sz[2] - lp[2].abs())
                .min(sz[1] - lp[1].abs());
            if (ex as f32) < period * 0.35 {
                k *= 0.85;
            }
            if n[1] > 0.5 {
                // Open top: the inside is darker.
                let inner = (sz[0] - lp[0].abs()).min(sz[2] - lp[2].abs());
                if (inner as f32) > period * 0.4 {
                    k *= 0.45;
                }
            }
        }
        Pattern::Tape => {
            let w = (sz[0].min(sz[2]) * 0.18) as f32;
            if (lp[2].abs() as f32) < w && (n[1] > 0.5 || n[2].abs() < 0.5) {
                alb = [
                    alb[0] * 1.15 + 0.05,
                    alb[1] * 1.12 + 0.05,
                    alb[2] * 1.05 + 0.05,
                ];
            }
        }
        Pattern::Speckle(c) => {
            let s = 1.0 / sz[0].max(sz[1]).max(0.02) as f32;
            let v = noise::value(
                (lp[0] as f32) * s * 6.0 + 11.0,
                (lp[1] as f32 + lp[2] as f32) * s * 6.0,
                77,
            ) + 0.5
                * noise::value(
                    (lp[0] as f32 + lp[1] as f32) * s * 17.0,
                    (lp[2] as f32) * s * 17.0,
                    78,
                );
            k *= 1.0 + c * v;
        }
        Pattern::Foliage(seed) => {
            let v = noise::value(
                (lp[0] * 9.0) as f32,
                (lp[1] * 9.0 + lp[2] * 7.0) as f32,
                seed ^ 0x55,
            );
            let v2 = noise::value(
                (lp[0] * 31.0) as f32,
                (lp[1] * 29.0 + lp[2] * 23.0) as f32,
                seed ^ 0x66,
            );
            k *= 0.75 + 0.3 * v + 0.25 * v2;
        }
        Pattern::Glass => {
            let up = n[1].max(0.0) as f32;
            let refl = 0.25 + 0.5 * up;
            return [
                alb[0] + light.sky[0] * refl * 0.35,
                alb[1] + light.sky[1] * refl * 0.35,
                alb[2] + light.sky[2] * refl * 0.35,
            ];
        }
    }
    let ndl = dot(n, light.sun_dir).max(0.0) as f32;
    let sky = 0.55 + 0.45 * n[1] as f32;
    let lit = light.ambient * sky + light.sun * ndl * sun_vis;
    // Blinn-Phong highlight for glossy surfaces.
    let h = normalize([
        light.sun_dir[0] - view[0],
        light.sun_dir[1] - view[1],
        light.sun_dir[2] - view[2],
    ]);
    let spec = if m.gloss > 0.0 && ndl > 0.0 {
        m.gloss * (dot(n, h).max(0.0) as f32).powi(24) * light.sun * sun_vis
    } else {
        0.0
    };
    [
        alb[0] * k * lit + spec,
        alb[1] * k * lit + spec,
        alb[2] * k * lit + spec,
    ]
}

/// One obstacle of a frame with the facts the polygons file records.
#[derive(Clone, Debug)]
pub struct Obstacle {
    /// Class.
    pub class: Class,
    /// Shape description, e.g. "plastic crate".
    pub shape: &'static str,
    /// Distance from the camera along the road.
    pub distance_m: f64,
    /// Height above the road.
    pub height_m: f64,
    /// Width across the road.
    pub width_m: f64,
    /// Geometry.
    pub object: Object3D,
    /// Ground shadows it casts.
    pub casters: Vec<Caster>,
}

fn mat(albedo: [f32; 3], pattern: Pattern, gloss: f32) -> Material {
    Material {
        albedo,
        pattern,
        gloss,
    }
}

fn jitter_colour(rng: &mut Rng, base: [f32; 3], amount: f64) -> [f32; 3] {
    let v = rng.uniform(1.0 - amount, 1.0 + amount) as f32;
    let mut c = [0.0; 3];
    for (k, out) in c.iter_mut().enumerate() {
        *out = (base[k] * v * rng.uniform(0.95, 1.05) as f32).clamp(0.02, 0.95);
    }
    c
}

/// Colour of an obstacle: often close to the asphalt, else from the class's palette.
fn obstacle_colour(
    rng: &mut Rng,
    cfg: &ObstacleConfig,
    asphalt: [f32; 3],
    palette: &[[f32; 3]],
) -> [f32; 3] {
    if rng.chance(cfg.asphalt_like_prob) {
        let s = rng.uniform(0.7, 1.35) as f32;
        let tint = rng.uniform(-0.03, 0.03) as f32;
        [
            (asphalt[0] * s + tint).clamp(0.02, 0.95),
            (asphalt[1] * s).clamp(0.02, 0.95),
            (asphalt[2] * s - tint).clamp(0.02, 0.95),
        ]
    } else {
        let base = *rng.pick(palette).expect("non-empty palette");
        jitter_colour(rng, base, 0.15)
    }
}

fn pick_class(rng: &mut Rng, cfg: &ObstacleConfig) -> Class {
    let w = &cfg.shapes;
    let ws = [w.crate_box, w.cylinder, w.ball, w.rock, w.toy];
    let total: f64 = ws.iter().sum();
    let mut x = rng.uniform(0.0, total);
    for (i, v) in ws.iter().enumerate() {
        if x < *v {
            return Class::ALL[i];
        }
        x -= v;
    }
    Class::Rock
}

/// Draws an index from relative weights.
pub fn pick_weighted(rng: &mut Rng, ws: &[f64]) -> usize {
    let total: f64 = ws.iter().sum();
    let mut x = rng.uniform(0.0, total);
    for (i, v) in ws.iter().enumerate() {
        if x < *v {
            return i;
        }
        x -= v;
    }
    ws.len() - 1
}

/// Height and distance of one obstacle from the configured mixture.
pub fn sample_size_distance(rng: &mut Rng, cfg: &ObstacleConfig) -> (f64, f64) {
    if rng.chance(cfg.small_far_share) {
        let d = rng.uniform(cfg.small_far_distance_min_m, cfg.small_far_distance_max_m);
        let h = rng.log_uniform(
            cfg.height_min_m,
            cfg.small_far_height_max_m.max(cfg.height_min_m * 1.0001),
        );
        (h, d)
    } else {
        let d = rng.log_uniform(
            cfg.distance_min_m,
            cfg.distance_max_m.max(cfg.distance_min_m * 1.0001),
        );
        let h = rng.log_uniform(
            cfg.height_min_m,
            cfg.height_max_m.max(cfg.height_min_m * 1.0001),
        );
        (h, d)
    }
}

/// Builds an obstacle of `class` and height `h` standing at road point (x, z).
pub fn build_obstacle(
    rng: &mut Rng,
    cfg: &ObstacleConfig,
    class: Class,
    h: f64,
    x: f64,
    z: f64,
    asphalt: [f32; 3],
) -> (Object3D, &'static str) {
    let yaw = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
    let label = class.label_id();
    match class {
        Class::Crate => {
            let w = h * rng.uniform(1.0, 2.0);
            let dep = w * rng.uniform(0.6, 1.0);
            let half = [w / 2.0, h / 2.0, dep / 2.0];
            let c = [x, h / 2.0, z];
            let (pattern, shape, palette): (Pattern, &'static str, &[[f32; 3]]) = match rng.below(3)
            {
                0 => (
                    Pattern::Slats((h / 5.0) as f32),
                    "plastic crate",
                    &[
                        [0.45, 0.47, 0.48],
                        [0.15, 0.25, 0.55],
                        [0.6, 0.12, 0.1],
                        [0.15, 0.4, 0.2],
                        [0.75, 0.6, 0.1],
                        [0.1, 0.1, 0.1],
                    ],
                ),
                1 => (
                    Pattern::Tape,
                    "cardboard box",
                    &[[0.55, 0.42, 0.28], [0.48, 0.38, 0.27], [0.7, 0.66, 0.6]],
                ),
                _ => (
                    Pattern::Speckle(0.12),
                    "block",
                    &[[0.55, 0.55, 0.53], [0.45, 0.33, 0.22], [0.3, 0.3, 0.32]],
                ),
            };
            let col = obstacle_colour(rng, cfg, asphalt, palette);
            let gloss = if shape == "plastic crate" { 0.15 } else { 0.0 };
            (
                Object3D::new(
                    vec![Prim {
                        shape: Shape::Cuboid { c, half, yaw },
                        mat: mat(col, pattern, gloss),
                    }],
                    label,
                ),
                shape,
            )
        }
        Class::Cylinder => {
            let palette: &[[f32; 3]] = &[
                [0.7, 0.7, 0.72],
                [0.1, 0.2, 0.5],
                [0.75, 0.35, 0.1],
                [0.2, 0.2, 0.2],
                [0.5, 0.1, 0.1],
                [0.2, 0.45, 0.25],
            ];
            let col = obstacle_colour(rng, cfg, asphalt, palette);
            if rng.chance(0.35) {
                let r = h / 2.0;
                let half_len = h * rng.uniform(1.0, 2.5);
                (
                    Object3D::new(
                        vec![Prim {
                            shape: Shape::Cylinder {
                                c: [x, r, z],
                                r,
                                half_len,
                                lying: true,
                                yaw,
                            },
                            mat: mat(col, Pattern::Speckle(0.08), 0.1),
                        }],
                        label,
                    ),
                    "lying cylinder",
                )
            } else {
                let r = h * rng.uniform(0.2, 0.5);
                (
                    Object3D::new(
                        vec![Prim {
                            shape: Shape::Cylinder {
                                c: [x, h / 2.0, z],
                                r,
                                half_len: h / 2.0,
                                lying: false,
                                yaw,
                            },
                            mat: mat(col, Pattern::Plain, 0.3),
                        }],
                        label,
                    ),
                    "upright cylinder",
                )
            }
        }
        Class::Ball => {
            let palette: &[[f32; 3]] = &[
                [0.8, 0.8, 0.78],
                [0.7, 0.15, 0.1],
                [0.15, 0.3, 0.7],
                [0.8, 0.65, 0.1],
                [0.2, 0.6, 0.3],
            ];
            let col = obstacle_colour(rng, cfg, asphalt, palette);
            let r = h / 2.0;
            (
                Object3D::new(
                    vec![Prim {
                        shape: Shape::Ellipsoid {
                            c: [x, r, z],
                            radii: [r, r, r],
                            yaw,
                        },
                        mat: mat(col, Pattern::Speckle(0.06), 0.4),
                    }],
                    label,
                ),
                "ball",
            )
        }
        Class::Rock => {
            let palette: &[[f32; 3]] = &[
                [0.42, 0.4, 0.37],
                [0.35, 0.3, 0.25],
                [0.5, 0.48, 0.45],
                [0.25, 0.25, 0.25],
            ];
            let col = obstacle_colour(rng, cfg, asphalt, palette);
            // Flat: wider than high, but a lump rather than a boulder.
            let w = (h * rng.uniform(1.5, 3.5)).min((h * 1.5).max(1.0));
            let ry = h / 1.7;
            let mut prims = vec![Prim {
                shape: Shape::Ellipsoid {
                    c: [x, ry * 0.7, z],
                    radii: [w / 2.0, ry, w / 2.0 * rng.uniform(0.5, 0.9)],
                    yaw,
                },
                mat: mat(col, Pattern::Speckle(0.2), 0.0),
            }];
            for _ in 0..(1 + rng.below(2)) {
                let a = rng.uniform(0.0, std::f64::consts::TAU);
                let off = w * rng.uniform(0.15, 0.35);
                let rr = ry * rng.uniform(0.5, 0.85);
                prims.push(Prim {
                    shape: Shape::Ellipsoid {
                        c: [x + off * a.cos(), rr * 0.6, z + off * a.sin()],
                        radii: [w * rng.uniform(0.2, 0.35), rr, w * rng.uniform(0.2, 0.35)],
                        yaw: rng.uniform(0.0, std::f64::consts::PI),
                    },
                    mat: mat(jitter_colour(rng, col, 0.08), Pattern::Speckle(0.2), 0.0),
                });
            }
            (Object3D::new(prims, label), "flat rock")
        }
        Class::Toy => {
            let palette: &[[f32; 3]] = &[
                [0.8, 0.1, 0.1],
                [0.1, 0.3, 0.8],
                [0.9, 0.75, 0.1],
                [0.1, 0.6, 0.2],
                [0.9, 0.45, 0.1],
            ];
            let col = obstacle_colour(rng, cfg, asphalt, palette);
            let dark = [0.05, 0.05, 0.05];
            if rng.chance(0.5) {
                // Toy car: body, cabin, four wheels.
                let len = h * 2.2;
                let wid = h * 1.1;
                let wr = h * 0.22;
                let (s, c) = yaw.sin_cos();
                let at = |lx: f64, lz: f64| [x + lx * c - lz * s, 0.0, z + lx * s + lz * c];
                let mut prims = vec![
                    Prim {
                        shape: Shape::Cuboid {
                            c: [x, wr + h * 0.22, z],
                            half: [len / 2.0, h * 0.22, wid / 2.0],
                            yaw,
                        },
                        mat: mat(col, Pattern::Plain, 0.5),
                    },
                    Prim {
                        shape: Shape::Cuboid {
                            c: [x, wr + h * 0.44 + (h - wr - h * 0.44) / 2.0, z],
                            half: [len * 0.25, (h - wr - h * 0.44) / 2.0, wid * 0.45],
                            yaw,
                        },
                        mat: mat([0.1, 0.12, 0.15], Pattern::Glass, 0.0),
                    },
                ];
                for (lx, lz) in [(0.3, 0.5), (0.3, -0.5), (-0.3, 0.5), (-0.3, -0.5)] {
                    let p = at(lx * len, lz * wid);
                    prims.push(Prim {
                        shape: Shape::Cylinder {
                            c: [p[0], wr, p[2]],
                            r: wr,
                            half_len: wid * 0.08,
                            lying: true,
                            yaw: yaw + std::f64::consts::FRAC_PI_2,
                        },
                        mat: mat(dark, Pattern::Plain, 0.0),
                    });
                }
                (Object3D::new(prims, label), "toy car")
            } else {
                // Toy figure: body cylinder and a head.
                let hr = h * 0.18;
                let body = h - 2.0 * hr;
                let prims = vec![
                    Prim {
                        shape: Shape::Cylinder {
                            c: [x, body / 2.0, z],
                            r: h * 0.2,
                            half_len: body / 2.0,
                            lying: false,
                            yaw,
                        },
                        mat: mat(col, Pattern::Plain, 0.4),
                    },
                    Prim {
                        shape: Shape::Ellipsoid {
                            c: [x, body + hr, z],
                            radii: [hr, hr, hr],
                            yaw,
                        },
                        mat: mat(
                            jitter_colour(rng, [0.85, 0.7, 0.55], 0.1),
                            Pattern::Plain,
                            0.3,
                        ),
                    },
                ];
                (Object3D::new(prims, label), "toy figure")
            }
        }
    }
}

/// The ground shadows of an obstacle: ambient occlusion under it and, in sunshine, a cast
/// shadow away from the sun.
pub fn obstacle_casters(obj: &Object3D, light: &Light) -> Vec<Caster> {
    let cx = 0.5 * (obj.bmin[0] + obj.bmax[0]);
    let cz = 0.5 * (obj.bmin[2] + obj.bmax[2]);
    let r = 0.5 * (obj.bmax[0] - obj.bmin[0]).max(obj.bmax[2] - obj.bmin[2]) * 0.8;
    let h = obj.bmax[1];
    let mut v = vec![Caster::ambient([cx, cz], [cx, cz], r * 1.3, r * 0.7, 0.65)];
    let sd = light.sun_dir;
    if light.sun > 0.05 && sd[1] > 0.05 {
        let len = h / sd[1] * 0.85;
        let dx = -sd[0] * len;
        let dz = -sd[2] * len;
        let fall = (dx * dx + dz * dz).sqrt().max(1e-6);
        // The shadow tip narrows for round and low objects; a capsule with the footprint
        // radius is close enough at road-scene scale.
        v.push(Caster::sun(
            [cx, cz],
            [
                cx + dx * (1.0 - r / fall).max(0.0),
                cz + dz * (1.0 - r / fall).max(0.0),
            ],
            r * 0.9,
            r * 0.3,
            1.0,
        ));
    }
    v
}

/// Places the obstacles of a frame on the free road, in front of the camera and not under the
/// hood. `road_half` is the half width of the drivable road (centred on x = 0), `cam_z` the
/// camera position along the road, `visible` tells whether a road point shows in the image
/// above the hood.
#[allow(clippy::too_many_arguments)]
pub fn place_obstacles(
    rng: &mut Rng,
    cfg: &ObstacleConfig,
    road_half: f64,
    cam_z: f64,
    asphalt: [f32; 3],
    light: &Light,
    visible: &dyn Fn(f64, f64) -> bool,
    blocked: &dyn Fn(f64, f64, f64) -> bool,
) -> Vec<Obstacle> {
    let n = pick_weighted(rng, &cfg.count_weights);
    let mut out: Vec<Obstacle> = Vec::new();
    for _ in 0..n {
        let mut obj_rng = rng.fork();
        for _attempt in 0..30 {
            let class = pick_class(&mut obj_rng, cfg);
            let (h, d) = sample_size_distance(&mut obj_rng, cfg);
            let lim = road_half - cfg.edge_margin_m - h * 1.5;
            if lim <= 0.0 {
                continue;
            }
            let x = obj_rng.uniform(-lim, lim);
            let z = cam_z + d;
            if !visible(x, z) || blocked(x, z, h * 1.5) {
                continue;
            }
            let (object, shape) = build_obstacle(&mut obj_rng, cfg, class, h, x, z, asphalt);
            let lo = object.bmin;
            let hi = object.bmax;
            if lo[0] < -road_half + cfg.edge_margin_m || hi[0] > road_half - cfg.edge_margin_m {
                continue;
            }
            let clash = out.iter().any(|o| {
                lo[0] - cfg.spacing_m < o.object.bmax[0]
                    && o.object.bmin[0] < hi[0] + cfg.spacing_m
                    && lo[2] - cfg.spacing_m < o.object.bmax[2]
                    && o.object.bmin[2] < hi[2] + cfg.spacing_m
            });
            if clash {
                continue;
            }
            let casters = obstacle_casters(&object, light);
            out.push(Obstacle {
                class,
                shape,
                distance_m: d,
                height_m: hi[1],
                width_m: hi[0] - lo[0],
                object,
                casters,
            });
            break;
        }
    }
    out
}

/// A parked car at road point (x, z) facing along the road; label 0.
pub fn parked_car(rng: &mut Rng, x: f64, z: f64) -> Object3D {
    let palette: [[f32; 3]; 7] = [
        [0.6, 0.6, 0.62],
        [0.08, 0.08, 0.09],
        [0.8, 0.8, 0.8],
        [0.45, 0.06, 0.05],
        [0.1, 0.15, 0.35],
        [0.3, 0.32, 0.33],
        [0.55, 0.5, 0.42],
    ];
    let col = jitter_colour(rng, *rng.clone().pick(&palette).expect("palette"), 0.1);
    let _ = rng.next_u64();
    let len = rng.uniform(3.8, 4.9);
    let wid = rng.uniform(1.7, 1.9);
    let yaw = std::f64::consts::FRAC_PI_2 + rng.uniform(-0.03, 0.03);
    let body_h = rng.uniform(0.6, 0.8);
    let clear = 0.3;
    let cab_h = rng.uniform(0.45, 0.6);
    let paint = mat(col, Pattern::Plain, 0.5);
    let mut prims = vec![
        Prim {
            shape: Shape::Cuboid {
                c: [x, clear + body_h / 2.0, z],
                half: [len / 2.0, body_h / 2.0, wid / 2.0],
                yaw,
            },
            mat: paint,
        },
        Prim {
            shape: Shape::Cuboid {
                c: [x, clear + body_h + cab_h / 2.0, z - len * 0.05],
                half: [len * 0.27, cab_h / 2.0, wid * 0.44],
                yaw,
            },
            mat: mat([0.06, 0.07, 0.08], Pattern::Glass, 0.0),
        },
        Prim {
            shape: Shape::Cuboid {
                c: [x, clear + body_h + cab_h + 0.02, z - len * 0.05],
                half: [len * 0.25, 0.03, wid * 0.42],
                yaw,
            },
            mat: paint,
        },
        Prim {
            shape: Shape::Cuboid {
                c: [x, clear * 0.5, z],
                half: [len / 2.0 - 0.2, clear * 0.5, wid / 2.0 - 0.15],
                yaw,
            },
            mat: mat([0.03, 0.03, 0.03], Pattern::Plain, 0.0),
        },
    ];
    for lz in [len * 0.33, -len * 0.33] {
        for lx in [wid / 2.0 - 0.1, -wid / 2.0 + 0.1] {
            prims.push(Prim {
                shape: Shape::Cylinder {
                    c: [x + lx, 0.32, z + lz],
                    r: 0.32,
                    half_len: 0.1,
                    lying: true,
                    yaw: 0.0,
                },
                mat: mat([0.04, 0.04, 0.04], Pattern::Plain, 0.0),
            });
        }
    }
    Object3D::new(prims, LABEL_IGNORE)
}

/// A sign post at road point (x, z): pole and a plate facing the traffic; label 0.
pub fn sign_post(rng: &mut Rng, x: f64, z: f64) -> Object3D {
    let h = rng.uniform(2.0, 2.8);
    let plates: [[f32; 3]; 4] = [
        [0.8, 0.8, 0.8],
        [0.1, 0.25, 0.6],
        [0.7, 0.12, 0.1],
        [0.8, 0.65, 0.1],
    ];
    let plate = *rng.clone().pick(&plates).expect("plates");
    let _ = rng.next_u64();
    let size = rng.uniform(0.25, 0.35);
    Object3D::new(
        vec![
            Prim {
                shape: Shape::Cylinder {
                    c: [x, h / 2.0, z],
                    r: 0.035,
                    half_len: h / 2.0,
                    lying: false,
                    yaw: 0.0,
                },
                mat: mat([0.5, 0.5, 0.52], Pattern::Plain, 0.3),
            },
            Prim {
                shape: Shape::Cuboid {
                    c: [x, h - size, z - 0.05],
                    half: [size, size, 0.015],
                    yaw: rng.uniform(-0.2, 0.2),
                },
                mat: mat(plate, Pattern::Plain, 0.2),
            },
        ],
        LABEL_IGNORE,
    )
}

/// A bush at road point (x, z): a few low foliage lumps; label 0.
pub fn bush(rng: &mut Rng, x: f64, z: f64) -> Object3D {
    let r = rng.uniform(0.4, 1.1);
    let green = [
        rng.uniform(0.14, 0.26) as f32,
        rng.uniform(0.24, 0.36) as f32,
        rng.uniform(0.08, 0.16) as f32,
    ];
    let seed = rng.next_u64() as u32;
    let mut prims = Vec::new();
    for k in 0..(2 + rng.below(3)) {
        let lr = r * rng.uniform(0.6, 1.0);
        let off = r * rng.uniform(0.0, 0.8);
        let a = rng.uniform(0.0, std::f64::consts::TAU);
        prims.push(Prim {
            shape: Shape::Ellipsoid {
                c: [x + off * a.cos(), lr * 0.7, z + off * a.sin()],
                radii: [lr, lr * rng.uniform(0.7, 1.0), lr],
                yaw: 0.0,
            },
            mat: mat(green, Pattern::Foliage(seed.wrapping_add(k as u32)), 0.0),
        });
    }
    Object3D::new(prims, LABEL_IGNORE)
}

/// A tree at road point (x, z): trunk and ragged crown; label 0.
pub fn tree(rng: &mut Rng, x: f64, z: f64) -> Object3D {
    let trunk_h = rng.uniform(1.8, 3.5);
    let trunk_r = rng.uniform(0.1, 0.22);
    let crown_r = rng.uniform(1.5, 3.2);
    let green = [
        rng.uniform(0.16, 0.3) as f32,
        rng.uniform(0.26, 0.4) as f32,
        rng.uniform(0.1, 0.18) as f32,
    ];
    let seed = rng.next_u64() as u32;
    let cy = trunk_h + crown_r * 0.9;
    let mut prims = vec![
        Prim {
            shape: Shape::Cylinder {
                c: [x, (trunk_h + crown_r) / 2.0, z],
                r: trunk_r,
                half_len: (trunk_h + crown_r) / 2.0,
                lying: false,
                yaw: 0.0,
            },
            mat: mat([0.2, 0.17, 0.13], Pattern::Speckle(0.2), 0.0),
        },
        Prim {
            shape: Shape::Ellipsoid {
                c: [x, cy, z],
                radii: [
                    crown_r * 0.85,
                    crown_r * rng.uniform(0.8, 1.1),
                    crown_r * 0.85,
                ],
                yaw: 0.0,
            },
            mat: mat(green, Pattern::Foliage(seed), 0.0),
        },
    ];
    // Lumps around the crown break its outline into clusters of foliage.
    for k in 0..(2 + rng.below(3)) {
        let a = rng.uniform(0.0, std::f64::consts::TAU);
        let el = rng.uniform(-0.4, 0.9);
        let off = crown_r * rng.uniform(0.45, 0.7);
        let lr = crown_r * rng.uniform(0.35, 0.6);
        let shade = rng.uniform(0.8, 1.2) as f32;
        prims.push(Prim {
            shape: Shape::Ellipsoid {
                c: [
                    x + off * el.cos() * a.cos(),
                    cy + off * el.sin(),
                    z + off * el.cos() * a.sin(),
                ],
                radii: [lr, lr * rng.uniform(0.7, 1.0), lr],
                yaw: 0.0,
            },
            mat: mat(
                [green[0] * shade, green[1] * shade, green[2] * shade],
                Pattern::Foliage(seed.wrapping_add(k as u32 + 1)),
                0.0,
            ),
        });
    }
    Object3D::new(prims, LABEL_IGNORE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_hit_where_expected() {
        let o = [0.0, 1.0, 0.0];
        let d = [0.0, 0.0, 1.0];
        let b = Shape::Cuboid {
            c: [0.0, 1.0, 10.0],
            half: [0.5, 0.5, 0.5],
            yaw: 0.3,
        };
        let (t, n, _, _) = b.intersect(o, d, 0.0).unwrap();
        assert!(t > 9.3 && t < 9.5 && n[2] < 0.0);
        let s = Shape::Ellipsoid {
            c: [0.0, 1.0, 10.0],
            radii: [1.0; 3],
            yaw: 0.0,
        };
        let (t, n, _, _) = s.intersect(o, d, 0.0).unwrap();
        assert!((t - 9.0).abs() < 1e-9 && (n[2] + 1.0).abs() < 1e-9);
        let c = Shape::Cylinder {
            c: [0.0, 1.0, 10.0],
            r: 0.5,
            half_len: 0.5,
            lying: false,
            yaw: 0.0,
        };
        assert!((c.intersect(o, d, 0.0).unwrap().0 - 9.5).abs() < 1e-9);
        let lying = Shape::Cylinder {
            c: [0.0, 1.0, 10.0],
            r: 0.5,
            half_len: 2.0,
            lying: true,
            yaw: 0.0,
        };
        assert!((lying.intersect(o, d, 0.0).unwrap().0 - 9.5).abs() < 1e-9);
        assert!(b.intersect([3.0, 1.0, 0.0], d, 0.0).is_none());
    }

    #[test]
    fn obstacle_mixture_follows_config() {
        let cfg = ObstacleConfig::default();
        let mut rng = Rng::new(5);
        let n = 4000;
        let mut small_far = 0;
        for _ in 0..n {
            let (h, d) = sample_size_distance(&mut rng, &cfg);
            assert!((cfg.height_min_m..=cfg.height_max_m).contains(&h));
            assert!((cfg.distance_min_m..=cfg.distance_max_m).contains(&d));
            if (20.0..=50.0).contains(&d) && h <= 0.35 {
                small_far += 1;
            }
        }
        assert!(small_far as f64 / n as f64 > 0.6, "{small_far}");
    }

    #[test]
    fn obstacles_stand_on_the_road() {
        let cfg = ObstacleConfig::default();
        let light = Light {
            sun_dir: normalize([0.3, 0.7, 0.4]),
            sun: 0.6,
            ambient: 0.5,
            sky: [0.8; 3],
        };
        for seed in 0..20 {
            let mut rng = Rng::new(seed);
            for class in Class::ALL {
                let (o, _) = build_obstacle(&mut rng, &cfg, class, 0.3, 0.0, 20.0, [0.4; 3]);
                assert!(
                    o.bmin[1] > -0.1 && o.bmax[1] < 0.36,
                    "{class:?} {:?} {:?}",
                    o.bmin,
                    o.bmax
                );
            }
            let obs = place_obstacles(
                &mut rng,
                &cfg,
                3.5,
                0.0,
                [0.4; 3],
                &light,
                &|_, _| true,
                &|_, _, _| false,
            );
            for o in obs {
                assert!(o.object.bmin[0] >= -3.5 && o.object.bmax[0] <= 3.5);
            }
        }
    }
}
