//! The scene distribution of the synthetic generator, read from TOML.
//!
//! Every key has a default (the reference distribution, written out in
//! `configs/synth-default.toml`); a config file only needs the keys it changes. Unknown keys and
//! wrong types are errors that name the file and the key. Lengths are metres, angles degrees,
//! colours and contrasts are fractions of full scale (0..1, display space).

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole scene distribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Frames per scene: frames of one scene share road, surroundings and light, like the
    /// short sequences of Lost and Found.
    pub frames_per_scene: u32,
    /// How far the ego vehicle drives between two frames of a scene.
    pub frame_step_m: f64,
    /// Camera rig.
    pub camera: CameraConfig,
    /// Road surface and markings.
    pub road: RoadConfig,
    /// Everything beside the road.
    pub surroundings: SurroundingsConfig,
    /// The obstacles to be found.
    pub obstacles: ObstacleConfig,
    /// Sensor and lens.
    pub effects: EffectsConfig,
}

/// Camera rig (Lost and Found: Cityscapes-like stereo rig, left camera).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Focal length in pixels at 2048 px image width (scaled with --width).
    pub focal_px_at_2048: f64,
    /// Mean camera height above the road.
    pub height_m: f64,
    /// Standard deviation of the camera height (load, suspension).
    pub height_jitter_m: f64,
    /// Row of the horizon at zero pitch, as a fraction of the image height (400 / 1024).
    pub horizon_row_frac: f64,
    /// Standard deviation of the pitch angle.
    pub pitch_jitter_deg: f64,
    /// Standard deviation of the yaw angle relative to the road direction.
    pub yaw_jitter_deg: f64,
    /// Standard deviation of the lateral position of the car relative to its lane centre.
    pub lateral_jitter_m: f64,
    /// Top of the ego-vehicle hood at the image centre, as a fraction of the image height.
    pub hood_top_frac: f64,
    /// Top of the hood at the left and right image borders.
    pub hood_edge_frac: f64,
}

/// Road surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoadConfig {
    /// Narrowest road (kerb to kerb).
    pub width_min_m: f64,
    /// Widest road.
    pub width_max_m: f64,
    /// Darkest mean asphalt grey.
    pub asphalt_min: f64,
    /// Brightest mean asphalt grey.
    pub asphalt_max: f64,
    /// Contrast of the multi-scale asphalt texture (1 = reference).
    pub texture_contrast: f64,
    /// Chance that a scene has a centre line.
    pub centre_line_prob: f64,
    /// Chance that a centre line is dashed rather than solid.
    pub dashed_prob: f64,
    /// Chance that a scene has solid edge lines.
    pub edge_line_prob: f64,
    /// Dash length of dashed lines (German towns: 3 m dash, 6 m gap).
    pub dash_length_m: f64,
    /// Gap between dashes.
    pub dash_gap_m: f64,
    /// Width of a painted line.
    pub line_width_m: f64,
    /// How worn paint is (0 fresh, 1 nearly gone).
    pub marking_wear: f64,
    /// Chance that a scene has a zebra crossing ahead.
    pub zebra_prob: f64,
    /// Most manhole covers per scene.
    pub manholes_max: u32,
    /// Most repair patches (rectangles of other asphalt) per scene.
    pub patches_max: u32,
    /// Most tar seams per scene.
    pub tar_seams_max: u32,
    /// Density of cracks (0 none, 1 many).
    pub crack_density: f64,
    /// Chance that a stretch of the road is paved with stones instead of asphalt.
    pub paved_prob: f64,
    /// Kerb stone width.
    pub curb_width_m: f64,
    /// Narrowest sidewalk.
    pub sidewalk_min_m: f64,
    /// Widest sidewalk.
    pub sidewalk_max_m: f64,
}

/// Surroundings of the road.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurroundingsConfig {
    /// Chance that one side of the street is lined with buildings (else hedges, walls, open).
    pub building_prob: f64,
    /// Largest distance of facades behind the sidewalk.
    pub setback_max_m: f64,
    /// Lowest building.
    pub building_height_min_m: f64,
    /// Highest building.
    pub building_height_max_m: f64,
    /// Mean number of trees per 100 m and side.
    pub trees_per_100m: f64,
    /// Mean number of parked cars per 100 m and side.
    pub parked_cars_per_100m: f64,
    /// Mean number of sign posts per 100 m and side.
    pub poles_per_100m: f64,
    /// Mean number of bushes per 100 m and side.
    pub bushes_per_100m: f64,
    /// Chance that a verge is grass rather than pavement.
    pub grass_prob: f64,
    /// Chance of sunshine (hard cast shadows); otherwise overcast.
    pub sun_prob: f64,
    /// Lowest sun elevation.
    pub sun_elevation_min_deg: f64,
    /// Highest sun elevation.
    pub sun_elevation_max_deg: f64,
    /// Share of the light that comes directly from the sun on a sunny day.
    pub sun_share: f64,
}

/// Obstacles: how many, how big, how far, which shapes and colours.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Relative weight of 0, 1, 2, ... obstacles in a frame.
    pub count_weights: Vec<f64>,
    /// Nearest obstacle.
    pub distance_min_m: f64,
    /// Farthest obstacle.
    pub distance_max_m: f64,
    /// Lowest obstacle.
    pub height_min_m: f64,
    /// Highest obstacle.
    pub height_max_m: f64,
    /// Share of obstacles drawn from the small-and-far group (the hard cases of Lost and
    /// Found); the rest are log-uniform over the full height and distance ranges.
    pub small_far_share: f64,
    /// Nearest small-and-far obstacle.
    pub small_far_distance_min_m: f64,
    /// Farthest small-and-far obstacle.
    pub small_far_distance_max_m: f64,
    /// Highest small-and-far obstacle.
    pub small_far_height_max_m: f64,
    /// Chance that an obstacle's colour is close to the asphalt's.
    pub asphalt_like_prob: f64,
    /// Smallest gap between an obstacle and the road edge.
    pub edge_margin_m: f64,
    /// Smallest gap between two obstacles.
    pub spacing_m: f64,
    /// Relative frequency of each shape.
    pub shapes: ShapeWeights,
}

/// Relative frequency of the obstacle shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShapeWeights {
    /// Crates and boxes.
    pub crate_box: f64,
    /// Upright cylinders (buckets, cans, posts).
    pub cylinder: f64,
    /// Balls.
    pub ball: f64,
    /// Flat irregular rocks and lumps.
    pub rock: f64,
    /// Small toy-like composites.
    pub toy: f64,
}

/// Sensor and lens effects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EffectsConfig {
    /// Sensor noise standard deviation in the dark.
    pub noise_dark: f64,
    /// Additional noise standard deviation at full signal (shot noise grows with sqrt(signal)).
    pub noise_signal: f64,
    /// Blur strength (0 none, 1 a [1 2 1]/4 kernel in both directions).
    pub blur: f64,
    /// Standard deviation of the exposure, in stops.
    pub exposure_jitter_stops: f64,
    /// Standard deviation of each colour channel's white-balance gain.
    pub white_balance_jitter: f64,
    /// Brightness loss at the image corners.
    pub vignetting: f64,
    /// Colour saturation after the sensor (1 = as rendered; automotive cameras are muted).
    pub saturation: f64,
    /// Black level lift (haze, flare, sensor offset).
    pub black_level: f64,
    /// Mean white-balance gains (R, G, B): the Lost and Found camera renders slightly green.
    pub colour_cast: [f64; 3],
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            frames_per_scene: 4,
            frame_step_m: 2.5,
            camera: CameraConfig::default(),
            road: RoadConfig::default(),
            surroundings: SurroundingsConfig::default(),
            obstacles: ObstacleConfig::default(),
            effects: EffectsConfig::default(),
        }
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            focal_px_at_2048: 2260.0,
            height_m: 1.2,
            height_jitter_m: 0.03,
            horizon_row_frac: 0.39,
            pitch_jitter_deg: 0.25,
            yaw_jitter_deg: 1.5,
            lateral_jitter_m: 0.4,
            hood_top_frac: 0.89,
            hood_edge_frac: 0.96,
        }
    }
}

impl Default for RoadConfig {
    fn default() -> Self {
        Self {
            width_min_m: 5.5,
            width_max_m: 10.0,
            asphalt_min: 0.30,
            asphalt_max: 0.52,
            texture_contrast: 1.0,
            centre_line_prob: 0.6,
            dashed_prob: 0.7,
            edge_line_prob: 0.4,
            dash_length_m: 3.0,
            dash_gap_m: 6.0,
            line_width_m: 0.15,
            marking_wear: 0.3,
            zebra_prob: 0.2,
            manholes_max: 3,
            patches_max: 4,
            tar_seams_max: 3,
            crack_density: 0.5,
            paved_prob: 0.1,
            curb_width_m: 0.15,
            sidewalk_min_m: 1.5,
            sidewalk_max_m: 3.5,
        }
    }
}

impl Default for SurroundingsConfig {
    fn default() -> Self {
        Self {
            building_prob: 0.6,
            setback_max_m: 8.0,
            building_height_min_m: 4.0,
            building_height_max_m: 16.0,
            trees_per_100m: 6.0,
            parked_cars_per_100m: 5.0,
            poles_per_100m: 3.0,
            bushes_per_100m: 10.0,
            grass_prob: 0.5,
            sun_prob: 0.5,
            sun_elevation_min_deg: 20.0,
            sun_elevation_max_deg: 55.0,
            sun_share: 0.6,
        }
    }
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            count_weights: vec![0.15, 0.35, 0.3, 0.15, 0.05],
            distance_min_m: 5.0,
            distance_max_m: 60.0,
            height_min_m: 0.05,
            height_max_m: 1.0,
            small_far_share: 0.6,
            small_far_distance_min_m: 20.0,
            small_far_distance_max_m: 50.0,
            small_far_height_max_m: 0.35,
            asphalt_like_prob: 0.5,
            edge_margin_m: 0.3,
            spacing_m: 1.0,
            shapes: ShapeWeights::default(),
        }
    }
}

impl Default for ShapeWeights {
    fn default() -> Self {
        Self {
            crate_box: 0.35,
            cylinder: 0.15,
            ball: 0.15,
            rock: 0.2,
            toy: 0.15,
        }
    }
}

impl Default for EffectsConfig {
    fn default() -> Self {
        Self {
            noise_dark: 0.008,
            noise_signal: 0.018,
            blur: 0.6,
            exposure_jitter_stops: 0.2,
            white_balance_jitter: 0.03,
            vignetting: 0.25,
            saturation: 0.75,
            black_level: 0.04,
            colour_cast: [0.97, 1.0, 0.92],
        }
    }
}

fn check_range(name: &str, lo: f64, hi: f64, min: f64, max: f64) -> Result<()> {
    if !(lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max) {
        bail!("{name}: range {lo}..{hi} must be ordered and within {min}..{max}");
    }
    Ok(())
}

fn check_unit(name: &str, v: f64) -> Result<()> {
    check_range(name, v, v, 0.0, 1.0)
}

impl SynthConfig {
    /// Reads a config file; missing keys keep their defaults.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read config", path.display()))?;
        let cfg: Self = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{}: invalid config: {}", path.display(), e))?;
        cfg.validate()
            .with_context(|| format!("{}: invalid config", path.display()))?;
        Ok(cfg)
    }

    /// Checks that every value is usable (ranges ordered, probabilities in 0..1, ...); the
    /// error names the key.
    pub fn validate(&self) -> Result<()> {
        if !(1..=10_000).contains(&self.frames_per_scene) {
            bail!("frames_per_scene: must be 1..10000");
        }
        check_range(
            "frame_step_m",
            self.frame_step_m,
            self.frame_step_m,
            0.0,
            100.0,
        )?;
        let c = &self.camera;
        check_range(
            "camera.focal_px_at_2048",
            c.focal_px_at_2048,
            c.focal_px_at_2048,
            100.0,
            20_000.0,
        )?;
        check_range("camera.height_m", c.height_m, c.height_m, 0.3, 5.0)?;
        check_range(
            "camera.height_jitter_m",
            c.height_jitter_m,
            c.height_jitter_m,
            0.0,
            0.2,
        )?;
        check_range(
            "camera.horizon_row_frac",
            c.horizon_row_frac,
            c.horizon_row_frac,
            0.05,
            0.8,
        )?;
        check_range(
            "camera.pitch_jitter_deg",
            c.pitch_jitter_deg,
            c.pitch_jitter_deg,
            0.0,
            5.0,
        )?;
        check_range(
            "camera.yaw_jitter_deg",
            c.yaw_jitter_deg,
            c.yaw_jitter_deg,
            0.0,
            10.0,
        )?;
        check_range(
            "camera.lateral_jitter_m",
            c.lateral_jitter_m,
            c.lateral_jitter_m,
            0.0,
            2.0,
        )?;
        check_range(
            "camera.hood_top_frac",
            c.hood_top_frac,
            c.hood_edge_frac,
            c.horizon_row_frac + 0.05,
            1.0,
        )?;
        let r = &self.road;
        check_range(
            "road.width_min_m/width_max_m",
            r.width_min_m,
            r.width_max_m,
            3.0,
            30.0,
        )?;
        check_range(
            "road.asphalt_min/asphalt_max",
            r.asphalt_min,
            r.asphalt_max,
            0.0,
            1.0,
        )?;
        check_range(
            "road.texture_contrast",
            r.texture_contrast,
            r.texture_contrast,
            0.0,
            5.0,
        )?;
        for (n, v) in [
            ("road.centre_line_prob", r.centre_line_prob),
            ("road.dashed_prob", r.dashed_prob),
            ("road.edge_line_prob", r.edge_line_prob),
            ("road.marking_wear", r.marking_wear),
            ("road.zebra_prob", r.zebra_prob),
            ("road.crack_density", r.crack_density),
            ("road.paved_prob", r.paved_prob),
            (
                "surroundings.building_prob",
                self.surroundings.building_prob,
            ),
            ("surroundings.grass_prob", self.surroundings.grass_prob),
            ("surroundings.sun_prob", self.surroundings.sun_prob),
            ("surroundings.sun_share", self.surroundings.sun_share),
            ("obstacles.small_far_share", self.obstacles.small_far_share),
            (
                "obstacles.asphalt_like_prob",
                self.obstacles.asphalt_like_prob,
            ),
            ("effects.blur", self.effects.blur),
            ("effects.vignetting", self.effects.vignetting),
        ] {
            check_unit(n, v)?;
        }
        check_range(
            "road.dash_length_m",
            r.dash_length_m,
            r.dash_length_m,
            0.1,
            100.0,
        )?;
        check_range("road.dash_gap_m", r.dash_gap_m, r.dash_gap_m, 0.1, 100.0)?;
        check_range(
            "road.line_width_m",
            r.line_width_m,
            r.line_width_m,
            0.02,
            1.0,
        )?;
        check_range(
            "road.curb_width_m",
            r.curb_width_m,
            r.curb_width_m,
            0.02,
            1.0,
        )?;
        check_range(
            "road.sidewalk_min_m/sidewalk_max_m",
            r.sidewalk_min_m,
            r.sidewalk_max_m,
            0.0,
            20.0,
        )?;
        if r.manholes_max > 100 || r.patches_max > 100 || r.tar_seams_max > 100 {
            bail!("road.manholes_max/patches_max/tar_seams_max: at most 100");
        }
        let s = &self.surroundings;
        check_range(
            "surroundings.setback_max_m",
            s.setback_max_m,
            s.setback_max_m,
            0.0,
            100.0,
        )?;
        check_range(
            "surroundings.building_height_min_m/building_height_max_m",
            s.building_height_min_m,
            s.building_height_max_m,
            1.0,
            200.0,
        )?;
        check_range(
            "surroundings.trees_per_100m",
            s.trees_per_100m,
            s.trees_per_100m,
            0.0,
            100.0,
        )?;
        check_range(
            "surroundings.parked_cars_per_100m",
            s.parked_cars_per_100m,
            s.parked_cars_per_100m,
            0.0,
            40.0,
        )?;
        check_range(
            "surroundings.poles_per_100m",
            s.poles_per_100m,
            s.poles_per_100m,
            0.0,
            100.0,
        )?;
        check_range(
            "surroundings.bushes_per_100m",
            s.bushes_per_100m,
            s.bushes_per_100m,
            0.0,
            200.0,
        )?;
        check_range(
            "surroundings.sun_elevation_min_deg/sun_elevation_max_deg",
            s.sun_elevation_min_deg,
            s.sun_elevation_max_deg,
            5.0,
            85.0,
        )?;
        let o = &self.obstacles;
        if o.count_weights.is_empty()
            || o.count_weights.len() > 33
            || o.count_weights
                .iter()
                .any(|w| !(w.is_finite() && *w >= 0.0))
            || o.count_weights.iter().sum::<f64>() <= 0.0
        {
            bail!("obstacles.count_weights: 1 to 33 non-negative weights with a positive sum");
        }
        check_range(
            "obstacles.distance_min_m/distance_max_m",
            o.distance_min_m,
            o.distance_max_m,
            1.0,
            500.0,
        )?;
        check_range(
            "obstacles.height_min_m/height_max_m",
            o.height_min_m,
            o.height_max_m,
            0.01,
            3.0,
        )?;
        check_range(
            "obstacles.small_far_distance_min_m/small_far_distance_max_m",
            o.small_far_distance_min_m,
            o.small_far_distance_max_m,
            1.0,
            500.0,
        )?;
        check_range(
            "obstacles.small_far_height_max_m",
            o.small_far_height_max_m,
            o.small_far_height_max_m,
            o.height_min_m,
            3.0,
        )?;
        check_range(
            "obstacles.edge_margin_m",
            o.edge_margin_m,
            o.edge_margin_m,
            0.0,
            5.0,
        )?;
        check_range("obstacles.spacing_m", o.spacing_m, o.spacing_m, 0.0, 20.0)?;
        let w = &o.shapes;
        let ws = [w.crate_box, w.cylinder, w.ball, w.rock, w.toy];
        if ws.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || ws.iter().sum::<f64>() <= 0.0 {
            bail!("obstacles.shapes: weights must be non-negative with a positive sum");
        }
        let e = &self.effects;
        check_range("effects.noise_dark", e.noise_dark, e.noise_dark, 0.0, 0.5)?;
        check_range(
            "effects.noise_signal",
            e.noise_signal,
            e.noise_signal,
            0.0,
            0.5,
        )?;
        check_range(
            "effects.exposure_jitter_stops",
            e.exposure_jitter_stops,
            e.exposure_jitter_stops,
            0.0,
            3.0,
        )?;
        check_range(
            "effects.white_balance_jitter",
            e.white_balance_jitter,
            e.white_balance_jitter,
            0.0,
            0.5,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_file() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/synth-default.toml")
    }

    #[test]
    fn default_file_equals_built_in_default() {
        let cfg = SynthConfig::load(&default_file()).unwrap();
        assert_eq!(cfg, SynthConfig::default());
        SynthConfig::default().validate().unwrap();
    }

    #[test]
    fn serialised_default_round_trips() {
        let text = toml::to_string(&SynthConfig::default()).unwrap();
        let back: SynthConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, SynthConfig::default());
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let cfg: SynthConfig = toml::from_str("[camera]\nheight_m = 1.5\n").unwrap();
        assert_eq!(cfg.camera.height_m, 1.5);
        assert_eq!(cfg.road, RoadConfig::default());
    }

    #[test]
    fn bad_files_name_file_and_key() {
        let dir = std::env::temp_dir().join(format!("tod-synth-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cases = [
            ("type.toml", "[camera]\nheight_m = \"high\"\n", "height_m"),
            ("unknown.toml", "[camera]\nheigth_m = 1.2\n", "heigth_m"),
            ("syntax.toml", "[camera\nheight_m = 1.2\n", "syntax.toml"),
            (
                "range.toml",
                "[obstacles]\ndistance_min_m = 80.0\n",
                "obstacles.distance_min_m",
            ),
        ];
        for (file, text, want) in cases {
            let p = dir.join(file);
            std::fs::write(&p, text).unwrap();
            let e = format!("{:#}", SynthConfig::load(&p).unwrap_err());
            assert!(e.contains(file) && e.contains(want), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
