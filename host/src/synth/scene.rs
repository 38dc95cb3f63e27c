//! A scene: what stays the same over the frames of one synthetic sequence — the road (width,
//! asphalt tone, markings, patches, seams, manholes), both roadsides (kerb, sidewalk, verge,
//! facades, hedges, walls), trees and parked cars, the light and the sky.
//!
//! Takes the config and the scene's random stream; gives a [`Scene`] in the road frame
//! (x across, y up, z along the road, metres; the road centre is x = 0). Facade and sky
//! colours are computed here; the ground surface is in `ground.rs`.

use super::camera::Vec3;
use super::config::SynthConfig;
use super::ground::Caster;
use super::noise::{fbm, hash2, hash_unit, square_wave, value};
use super::obstacles::{bush, normalize, parked_car, sign_post, tree, Light, Object3D};
use crate::rng::Rng;

/// Paving of a sidewalk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SideKind {
    /// Small bricks in running bond.
    Bricks,
    /// Square concrete slabs.
    Slabs,
    /// Plain asphalt.
    Asphalt,
}

/// What lies between the sidewalk and the facades.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verge {
    /// Grass.
    Grass,
    /// Paved forecourt or parking.
    Pavement,
}

/// One side of the street (index 0: left, x < 0; index 1: right).
#[derive(Clone, Debug)]
pub struct Side {
    /// Kerb width.
    pub curb_w: f32,
    /// Kerb colour.
    pub curb_colour: [f32; 3],
    /// Sidewalk width.
    pub sidewalk_w: f32,
    /// Sidewalk paving.
    pub sidewalk: SideKind,
    /// Sidewalk colour.
    pub sidewalk_colour: [f32; 3],
    /// Verge kind.
    pub verge: Verge,
    /// Verge colour.
    pub verge_colour: [f32; 3],
    /// Distance of the facade plane from the road centre.
    pub facade_x: f64,
}

/// Kinds of vertical surfaces along the street.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FacadeKind {
    /// House or hall with windows.
    Building,
    /// Hedge.
    Hedge,
    /// Wall or fence.
    Wall,
}

/// A stretch of facade on one side.
#[derive(Clone, Debug)]
pub struct Facade {
    /// Start along the road.
    pub z0: f64,
    /// End along the road.
    pub z1: f64,
    /// Height.
    pub height: f64,
    /// Kind.
    pub kind: FacadeKind,
    /// Wall colour.
    pub colour: [f32; 3],
    /// Window spacing (buildings).
    pub window_pitch: f32,
    /// Floor height (buildings).
    pub floor: f32,
    /// Texture seed.
    pub seed: u32,
}

/// A rectangle of different asphalt.
#[derive(Clone, Copy, Debug)]
pub struct Patch {
    /// Across-road start.
    pub x0: f32,
    /// Across-road end.
    pub x1: f32,
    /// Along-road start.
    pub z0: f32,
    /// Along-road end.
    pub z1: f32,
    /// Brightness factor.
    pub tone: f32,
}

/// A tar seam line.
#[derive(Clone, Copy, Debug)]
pub struct Seam {
    /// Across the road (constant z) or along it (constant x).
    pub transverse: bool,
    /// The constant coordinate.
    pub pos: f32,
    /// Extent along the line.
    pub from: f32,
    /// Extent along the line.
    pub to: f32,
    /// Half width.
    pub half_w: f32,
}

/// Everything shared by the frames of one scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Half width of the drivable road.
    pub road_half: f64,
    /// Mean asphalt colour.
    pub asphalt: [f32; 3],
    /// Texture contrast.
    pub texture_contrast: f32,
    /// Texture seed.
    pub seed: u32,
    /// Centre line: `Some(dashed)`.
    pub centre_line: Option<bool>,
    /// Solid edge lines.
    pub edge_lines: bool,
    /// Half width of painted lines.
    pub line_half: f32,
    /// Dash length.
    pub dash_len: f32,
    /// Dash gap.
    pub dash_gap: f32,
    /// Paint wear.
    pub wear: f32,
    /// Paint colour.
    pub paint: [f32; 3],
    /// Zebra crossing: (start z, length).
    pub zebra: Option<(f32, f32)>,
    /// Manhole covers: (x, z, radius).
    pub manholes: Vec<(f32, f32, f32)>,
    /// Repair patches.
    pub patches: Vec<Patch>,
    /// Tar seams.
    pub seams: Vec<Seam>,
    /// Crack density.
    pub crack_density: f32,
    /// Paved stretch along z.
    pub paved: Option<(f32, f32)>,
    /// Colour of paving stones.
    pub paved_colour: [f32; 3],
    /// Across-road positions of wheel tracks.
    pub tracks: Vec<f32>,
    /// Left and right roadside.
    pub sides: [Side; 2],
    /// Facades of the left and right side, sorted by z.
    pub facades: [Vec<Facade>; 2],
    /// Trees and parked cars.
    pub objects: Vec<Object3D>,
    /// Ground shadows of trees, cars and buildings.
    pub casters: Vec<Caster>,
    /// Light.
    pub light: Light,
    /// Sky colour at the zenith.
    pub sky_top: [f32; 3],
    /// Sky colour at the horizon.
    pub sky_horizon: [f32; 3],
    /// Cloud cover 0..1.
    pub clouds: f32,
    /// Elevation of the distant tree line, radians.
    pub treeline: f64,
    /// Colour of the distant tree line.
    pub treeline_colour: [f32; 3],
    /// Lane centre the ego vehicle drives in.
    pub ego_x: f64,
}

fn grey(rng: &mut Rng, lo: f64, hi: f64, tint: f64) -> [f32; 3] {
    let v = rng.uniform(lo, hi);
    let t = rng.uniform(-tint, tint);
    [(v + t) as f32, v as f32, (v - t * 0.8) as f32]
}

/// How far along the road scene content is generated (metres ahead of the first frame).
const SCENE_AHEAD_M: f64 = 320.0;
/// How far behind the first frame scene content starts.
const SCENE_BEHIND_M: f64 = 30.0;

impl Scene {
    /// Draws a scene.
    pub fn new(cfg: &SynthConfig, rng: &mut Rng) -> Self {
        let r = &cfg.road;
        let s = &cfg.surroundings;
        let width = rng.uniform(r.width_min_m, r.width_max_m);
        let road_half = width / 2.0;
        let two_way = width >= 6.5;
        let a = rng.uniform(r.asphalt_min, r.asphalt_max);
        let tint = rng.uniform(-0.012, 0.012);
        let asphalt = [(a + tint) as f32, a as f32, (a - tint * 0.5 + 0.008) as f32];
        let seed = rng.next_u64() as u32;
        let centre_line =
            (two_way && rng.chance(r.centre_line_prob)).then(|| rng.chance(r.dashed_prob));
        let edge_lines = rng.chance(r.edge_line_prob);
        let end = SCENE_AHEAD_M as f32;
        let zebra = rng
            .chance(r.zebra_prob)
            .then(|| (rng.uniform(12.0, 60.0) as f32, rng.uniform(3.0, 5.0) as f32));
        let mut manholes = Vec::new();
        for _ in 0..rng.below(u64::from(r.manholes_max) + 1) {
            manholes.push((
                rng.uniform(-road_half * 0.7, road_half * 0.7) as f32,
                rng.uniform(6.0, 70.0) as f32,
                rng.uniform(0.28, 0.35) as f32,
            ));
        }
        let mut patches = Vec::new();
        for _ in 0..rng.below(u64::from(r.patches_max) + 1) {
            let x0 = rng.uniform(-road_half, road_half * 0.5) as f32;
            let z0 = rng.uniform(0.0, 90.0) as f32;
            patches.push(Patch {
                x0,
                x1: (x0 + rng.uniform(0.8, road_half) as f32).min(road_half as f32),
                z0,
                z1: z0 + rng.uniform(1.0, 12.0) as f32,
                tone: rng.uniform(0.75, 1.15) as f32,
            });
        }
        let mut seams = Vec::new();
        for _ in 0..rng.below(u64::from(r.tar_seams_max) + 1) {
            let transverse = rng.chance(0.5);
            seams.push(if transverse {
                Seam {
                    transverse,
                    pos: rng.uniform(5.0, 80.0) as f32,
                    from: -road_half as f32,
                    to: road_half as f32,
                    half_w: rng.uniform(0.015, 0.04) as f32,
                }
            } else {
                let from = rng.uniform(0.0, 40.0) as f32;
                Seam {
                    transverse,
                    pos: rng.uniform(-road_half, road_half) as f32,
                    from,
                    to: from + rng.uniform(10.0, 100.0) as f32,
                    half_w: rng.uniform(0.015, 0.04) as f32,
                }
            });
        }
        let paved = rng.chance(r.paved_prob).then(|| {
            let z0 = rng.uniform(10.0, 40.0) as f32;
            (z0, z0 + rng.uniform(5.0, 30.0) as f32)
        });
        let paved_colour = grey(rng, 0.35, 0.5, 0.03);
        let ego_x = if two_way { road_half / 2.0 } else { 0.0 };
        let mut tracks = Vec::new();
        for lane in if two_way {
            vec![-road_half / 2.0, road_half / 2.0]
        } else {
            vec![0.0]
        } {
            tracks.push((lane - 0.8) as f32);
            tracks.push((lane + 0.8) as f32);
        }
        let sides = [0, 1].map(|_| {
            let sidewalk = match rng.below(3) {
                0 => SideKind::Bricks,
                1 => SideKind::Slabs,
                _ => SideKind::Asphalt,
            };
            let sidewalk_colour = match sidewalk {
                SideKind::Bricks if rng.chance(0.4) => [
                    rng.uniform(0.45, 0.55) as f32,
                    rng.uniform(0.3, 0.36) as f32,
                    rng.uniform(0.26, 0.3) as f32,
                ],
                SideKind::Asphalt => grey(rng, 0.28, 0.42, 0.01),
                _ => grey(rng, 0.45, 0.6, 0.02),
            };
            let verge = if rng.chance(s.grass_prob) {
                Verge::Grass
            } else {
                Verge::Pavement
            };
            let verge_colour = match verge {
                Verge::Grass => [
                    rng.uniform(0.18, 0.28) as f32,
                    rng.uniform(0.26, 0.36) as f32,
                    rng.uniform(0.1, 0.16) as f32,
                ],
                Verge::Pavement => grey(rng, 0.4, 0.55, 0.02),
            };
            let sidewalk_w = rng.uniform(r.sidewalk_min_m, r.sidewalk_max_m) as f32;
            let curb_w = r.curb_width_m as f32;
            Side {
                curb_w,
                curb_colour: grey(rng, 0.55, 0.68, 0.01),
                sidewalk_w,
                sidewalk,
                sidewalk_colour,
                verge,
                verge_colour,
                facade_x: road_half
                    + f64::from(curb_w + sidewalk_w)
                    + rng.uniform(0.5, s.setback_max_m.max(0.5)),
            }
        });
        // Light and sky.
        let sunny = rng.chance(s.sun_prob);
        let elev = rng
            .uniform(s.sun_elevation_min_deg, s.sun_elevation_max_deg)
            .to_radians();
        let az = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
        let sun_dir = normalize([elev.cos() * az.sin(), elev.sin(), elev.cos() * az.cos()]);
        let share = if sunny { s.sun_share } else { 0.08 };
        let light = Light {
            sun_dir,
            sun: (share / sun_dir[1]) as f32,
            ambient: (1.0 - share) as f32,
            sky: if sunny {
                [0.75, 0.82, 0.92]
            } else {
                [0.85, 0.86, 0.88]
            },
        };
        let clouds = if sunny {
            rng.uniform(0.0, 0.5)
        } else {
            rng.uniform(0.7, 1.0)
        } as f32;
        let sky_top = if sunny {
            [0.42, 0.58, 0.85]
        } else {
            grey(rng, 0.72, 0.86, 0.01)
        };
        let sky_horizon = if sunny {
            [0.8, 0.85, 0.92]
        } else {
            grey(rng, 0.86, 0.95, 0.01)
        };
        let treeline = rng.uniform(0.008, 0.05);
        let treeline_colour = [
            rng.uniform(0.16, 0.26) as f32,
            rng.uniform(0.24, 0.34) as f32,
            rng.uniform(0.14, 0.22) as f32,
        ];

        // Facades, trees and parked cars along both sides.
        let mut facades: [Vec<Facade>; 2] = [Vec::new(), Vec::new()];
        let mut objects = Vec::new();
        let mut casters = Vec::new();
        let sd = light.sun_dir;
        let shadow_vec = |h: f64| [-sd[0] / sd[1] * h, -sd[2] / sd[1] * h];
        for (si, side) in sides.iter().enumerate() {
            let sign = if si == 0 { -1.0 } else { 1.0 };
            let buildings = rng.chance(s.building_prob);
            let mut z = -SCENE_BEHIND_M;
            while z < SCENE_AHEAD_M {
                let len = rng.uniform(8.0, 40.0);
                let kind = if buildings {
                    if rng.chance(0.8) {
                        Some(FacadeKind::Building)
                    } else {
                        None
                    }
                } else {
                    match rng.below(3) {
                        0 => Some(FacadeKind::Hedge),
                        1 => Some(FacadeKind::Wall),
                        _ => None,
                    }
                };
                if let Some(kind) = kind {
                    let height = match kind {
                        FacadeKind::Building => {
                            rng.uniform(s.building_height_min_m, s.building_height_max_m)
                        }
                        FacadeKind::Hedge => rng.uniform(1.0, 2.2),
                        FacadeKind::Wall => rng.uniform(0.8, 2.5),
                    };
                    let colour = match kind {
                        FacadeKind::Building => match rng.below(4) {
                            0 => [
                                rng.uniform(0.7, 0.85) as f32,
                                rng.uniform(0.65, 0.8) as f32,
                                rng.uniform(0.55, 0.7) as f32,
                            ],
                            1 => [
                                rng.uniform(0.5, 0.6) as f32,
                                rng.uniform(0.3, 0.38) as f32,
                                rng.uniform(0.25, 0.3) as f32,
                            ],
                            _ => grey(rng, 0.5, 0.82, 0.03),
                        },
                        FacadeKind::Hedge => [0.12, 0.2, 0.08],
                        FacadeKind::Wall => grey(rng, 0.4, 0.65, 0.03),
                    };
                    facades[si].push(Facade {
                        z0: z,
                        z1: z + len,
                        height,
                        kind,
                        colour,
                        window_pitch: rng.uniform(2.5, 4.0) as f32,
                        floor: rng.uniform(2.8, 3.5) as f32,
                        seed: rng.next_u64() as u32,
                    });
                    // A facade shades the street when the sun is behind it.
                    if light.sun > 0.3 && sd[0] * sign < 0.0 {
                        let v = shadow_vec(height);
                        let reach = v[0].abs();
                        casters.push(Caster::sun(
                            [sign * side.facade_x - sign * reach * 0.5, z + v[1]],
                            [sign * side.facade_x - sign * reach * 0.5, z + len + v[1]],
                            reach * 0.5,
                            0.3,
                            1.0,
                        ));
                    }
                }
                z += len
                    + if rng.chance(0.4) {
                        rng.uniform(3.0, 15.0)
                    } else {
                        0.0
                    };
            }
            // Trees on the sidewalk's outer edge or the verge.
            let tree_x = sign
                * (road_half
                    + f64::from(side.curb_w + side.sidewalk_w) * rng.uniform(0.6, 1.0)
                    + 0.3);
            let n_trees = ((SCENE_AHEAD_M + SCENE_BEHIND_M) / 100.0
                * s.trees_per_100m
                * rng.uniform(0.0, 2.0)) as u64;
            for _ in 0..n_trees {
                let tz = rng.uniform(-SCENE_BEHIND_M, SCENE_AHEAD_M);
                let mut trng = rng.fork();
                let t = tree(&mut trng, tree_x, tz);
                let crown = &t.prims[1].shape;
                if let super::obstacles::Shape::Ellipsoid { c, radii, .. } = crown {
                    if light.sun > 0.3 {
                        let v = shadow_vec(c[1]);
                        let mut cst = Caster::sun(
                            [c[0] + v[0], c[2] + v[1]],
                            [c[0] + v[0], c[2] + v[1]],
                            radii[0],
                            radii[0] * 0.4,
                            0.9,
                        );
                        cst.ragged = trng.next_u64() as u32 | 1;
                        casters.push(cst);
                        let tv = shadow_vec(c[1] - radii[1]);
                        casters.push(Caster::sun(
                            [c[0], c[2]],
                            [c[0] + tv[0], c[2] + tv[1]],
                            0.15,
                            0.08,
                            0.9,
                        ));
                    }
                }
                objects.push(t);
            }
            // Sign posts at the kerb, bushes on the verge.
            let span = (SCENE_AHEAD_M + SCENE_BEHIND_M) / 100.0;
            for _ in 0..((span * s.poles_per_100m * rng.uniform(0.0, 2.0)) as u64) {
                let pz = rng.uniform(-SCENE_BEHIND_M, SCENE_AHEAD_M);
                let px = sign * (road_half + f64::from(side.curb_w) + rng.uniform(0.3, 0.6));
                objects.push(sign_post(&mut rng.fork(), px, pz));
            }
            let verge_x = road_half + f64::from(side.curb_w + side.sidewalk_w);
            for _ in 0..((span * s.bushes_per_100m * rng.uniform(0.0, 2.0)) as u64) {
                let bz = rng.uniform(-SCENE_BEHIND_M, SCENE_AHEAD_M);
                let bx = sign * rng.uniform(verge_x + 0.5, side.facade_x.max(verge_x + 0.6));
                let b = bush(&mut rng.fork(), bx, bz);
                let r = 0.5 * (b.bmax[0] - b.bmin[0]);
                casters.push(Caster::ambient([bx, bz], [bx, bz], r, r * 0.6, 0.5));
                objects.push(b);
            }
            // Parked cars just off the road, along the kerb.
            let n_cars = ((SCENE_AHEAD_M + SCENE_BEHIND_M) / 100.0
                * s.parked_cars_per_100m
                * rng.uniform(0.0, 2.0)) as u64;
            let car_x = sign * (road_half + f64::from(side.curb_w) + 1.1);
            let mut zs: Vec<f64> = (0..n_cars)
                .map(|_| rng.uniform(-SCENE_BEHIND_M, SCENE_AHEAD_M))
                .collect();
            zs.sort_by(f64::total_cmp);
            let mut last = f64::NEG_INFINITY;
            for cz in zs {
                if cz - last < 5.5 {
                    continue;
                }
                last = cz;
                let mut crng = rng.fork();
                let car = parked_car(&mut crng, car_x, cz);
                let (lo, hi) = (car.bmin, car.bmax);
                let cx = 0.5 * (lo[0] + hi[0]);
                casters.push(Caster::ambient(
                    [cx, lo[2] + 0.9],
                    [cx, hi[2] - 0.9],
                    0.95,
                    0.6,
                    0.75,
                ));
                if light.sun > 0.3 {
                    let v = shadow_vec(0.9);
                    casters.push(Caster::sun(
                        [cx + v[0], lo[2] + 1.0 + v[1]],
                        [cx + v[0], hi[2] - 1.0 + v[1]],
                        0.9,
                        0.25,
                        1.0,
                    ));
                }
                objects.push(car);
            }
        }
        Scene {
            road_half,
            asphalt,
            texture_contrast: r.texture_contrast as f32,
            seed,
            centre_line,
            edge_lines,
            line_half: (r.line_width_m / 2.0) as f32,
            dash_len: r.dash_length_m as f32,
            dash_gap: r.dash_gap_m as f32,
            wear: r.marking_wear as f32,
            paint: grey(rng, 0.78, 0.9, 0.01),
            zebra,
            manholes,
            patches,
            seams: seams.into_iter().filter(|s| s.from < end).collect(),
            crack_density: r.crack_density as f32,
            paved,
            paved_colour,
            tracks,
            sides,
            facades,
            objects,
            casters,
            light,
            sky_top,
            sky_horizon,
            clouds,
            treeline,
            treeline_colour,
            ego_x,
        }
    }

    /// The facade segment of side `si` at z, if any.
    pub fn facade_at(&self, si: usize, z: f64) -> Option<&Facade> {
        let v = &self.facades[si];
        let i = v.partition_point(|f| f.z1 < z);
        v.get(i).filter(|f| f.z0 <= z && z <= f.z1)
    }

    /// Elevation (radians) of the distant tree line in the azimuth of direction `d`.
    pub fn treeline_at(&self, d: Vec3) -> f64 {
        let az = d[0].atan2(d[2]);
        let n = fbm(az as f32 * 120.0, 0.5, self.seed ^ 0xAB, 1.0, 4, 0.55, 0.0);
        self.treeline * (1.0 + 0.45 * f64::from(n))
    }

    /// Sky colour in direction `d` (road frame, not normalised) above a tree line at
    /// elevation `line` (from [`Scene::treeline_at`]); the flag tells a tree-line pixel.
    pub fn sky(&self, d: Vec3, line: f64) -> ([f32; 3], bool) {
        let flat = (d[0] * d[0] + d[2] * d[2]).sqrt().max(1e-9);
        let el = (d[1] / flat).atan();
        let az = d[0].atan2(d[2]);
        if el < line {
            let leaf = value(az as f32 * 900.0, el as f32 * 900.0, self.seed ^ 0xAC);
            let haze = 0.35;
            let c = self.treeline_colour;
            let k = 1.0 + 0.15 * leaf;
            return (
                [
                    c[0] * k + (self.sky_horizon[0] - c[0]) * haze,
                    c[1] * k + (self.sky_horizon[1] - c[1]) * haze,
                    c[2] * k + (self.sky_horizon[2] - c[2]) * haze,
                ],
                true,
            );
        }
        let t = ((el / 0.5) as f32).clamp(0.0, 1.0).sqrt();
        let mut c = [
            self.sky_horizon[0] + (self.sky_top[0] - self.sky_horizon[0]) * t,
            self.sky_horizon[1] + (self.sky_top[1] - self.sky_horizon[1]) * t,
            self.sky_horizon[2] + (self.sky_top[2] - self.sky_horizon[2]) * t,
        ];
        if self.clouds > 0.0 {
            // Clouds on a plane high above, so they flatten towards the horizon.
            let h = 1.0 / (d[1] / flat).max(0.02);
            let cx = (d[0] / flat * h) as f32;
            let cz = (d[2] / flat * h) as f32;
            let n = fbm(cx, cz, self.seed ^ 0xC1, 3.0, 4, 0.5, 0.0);
            let cov = ((n + self.clouds - 0.6) * 2.5).clamp(0.0, 1.0) * self.clouds;
            let white = [0.9, 0.9, 0.91];
            for k in 0..3 {
                c[k] += (white[k] - c[k]) * cov;
            }
        }
        (c, false)
    }

    /// Colour of facade `f` at height y and position z, with footprint `fp` metres.
    pub fn facade_colour(&self, f: &Facade, y: f64, z: f64, fp: f32) -> [f32; 3] {
        let yf = y as f32;
        let zf = z as f32;
        match f.kind {
            FacadeKind::Building => {
                let grain = fbm(zf, yf, f.seed, 2.0, 3, 0.5, fp);
                let mut c = [
                    f.colour[0] * (1.0 + 0.06 * grain),
                    f.colour[1] * (1.0 + 0.06 * grain),
                    f.colour[2] * (1.0 + 0.06 * grain),
                ];
                // Windows: a grid of dark, sky-reflecting panes; the ground floor is darker.
                let top = f.height as f32 - 0.6;
                if yf > 0.9 && yf < top {
                    let wx = square_wave(zf - f.z0 as f32 + 0.7, f.window_pitch, 1.3, fp);
                    let wy = square_wave(yf - 0.9, f.floor, 1.5, fp);
                    let w = wx * wy;
                    let lit = 0.5
                        + 0.5
                            * hash_unit(hash2(
                                (zf / f.window_pitch) as i32,
                                (yf / f.floor) as i32,
                                f.seed,
                            ));
                    let glass = [0.12 + 0.1 * lit, 0.14 + 0.1 * lit, 0.17 + 0.12 * lit];
                    for k in 0..3 {
                        c[k] += (glass[k] - c[k]) * w;
                    }
                }
                if yf < 0.4 {
                    c = [c[0] * 0.7, c[1] * 0.7, c[2] * 0.7];
                }
                c
            }
            FacadeKind::Hedge => {
                let n = fbm(zf, yf, f.seed, 0.6, 4, 0.6, fp);
                let k = 0.8 + 0.45 * n;
                [f.colour[0] * k, f.colour[1] * k * 1.1, f.colour[2] * k]
            }
            FacadeKind::Wall => {
                let n = fbm(zf, yf, f.seed, 1.0, 3, 0.5, fp);
                let joint = 1.0 - square_wave(zf, 2.5, 2.45, fp);
                let k = (1.0 + 0.08 * n) * (1.0 - 0.3 * joint);
                [f.colour[0] * k, f.colour[1] * k, f.colour[2] * k]
            }
        }
    }
}
