//! The ground plane: asphalt, markings and patterned ground, kerbs, sidewalks and verges, and
//! the shadows that fall on it.
//!
//! Takes a road-frame ground point (x across, z along the road, metres) and the pixel's
//! footprint on the ground (metres across and along the road). Every texture is a function of
//! road-plane coordinates, so it shrinks with distance like real perspective, and every
//! pattern is band-limited by the footprint (fading octaves, box-filtered stripes), so distant
//! ground averages instead of aliasing. Gives the surface colour (unlit, display space) and
//! whether the point is drivable road.

use super::noise::{band, band_weight, fbm, hash2, hash_unit, square_wave, value};
use super::scene::{Scene, SideKind, Verge};

/// Whether a caster blocks the sun or the sky light.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CasterKind {
    /// Blocks direct sunlight (cast shadow).
    Sun,
    /// Blocks sky light near a contact (ambient occlusion).
    Ambient,
}

/// A soft capsule-shaped shadow on the ground: points within `r` of the segment `a`-`b`
/// (road-frame x, z) are occluded by `strength`, fading over `soft` metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Caster {
    /// Segment start (x, z).
    pub a: [f64; 2],
    /// Segment end (x, z).
    pub b: [f64; 2],
    /// Radius.
    pub r: f64,
    /// Width of the soft edge.
    pub soft: f64,
    /// Occlusion at the centre (0..1).
    pub strength: f32,
    /// Sun or sky.
    pub kind: CasterKind,
    /// Ragged edge (foliage) noise seed, 0 for smooth.
    pub ragged: u32,
}

impl Caster {
    /// A cast shadow.
    pub fn sun(a: [f64; 2], b: [f64; 2], r: f64, soft: f64, strength: f32) -> Self {
        Self {
            a,
            b,
            r,
            soft,
            strength,
            kind: CasterKind::Sun,
            ragged: 0,
        }
    }

    /// A contact (ambient occlusion) shadow.
    pub fn ambient(a: [f64; 2], b: [f64; 2], r: f64, soft: f64, strength: f32) -> Self {
        Self {
            a,
            b,
            r,
            soft,
            strength,
            kind: CasterKind::Ambient,
            ragged: 0,
        }
    }

    /// Range of z the caster can touch.
    pub fn z_range(&self) -> (f64, f64) {
        let e = self.r + self.soft;
        (self.a[1].min(self.b[1]) - e, self.a[1].max(self.b[1]) + e)
    }

    /// Occlusion (0..1) at ground point (x, z).
    #[inline]
    pub fn occlusion(&self, x: f64, z: f64) -> f32 {
        let (e, lo_z) = (self.r + self.soft, self.a[1].min(self.b[1]));
        if z < lo_z - e || z > self.a[1].max(self.b[1]) + e {
            return 0.0;
        }
        if x < self.a[0].min(self.b[0]) - e || x > self.a[0].max(self.b[0]) + e {
            return 0.0;
        }
        let abx = self.b[0] - self.a[0];
        let abz = self.b[1] - self.a[1];
        let len2 = abx * abx + abz * abz;
        let s = if len2 > 1e-12 {
            (((x - self.a[0]) * abx + (z - self.a[1]) * abz) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dx = x - (self.a[0] + s * abx);
        let dz = z - (self.a[1] + s * abz);
        let mut d = (dx * dx + dz * dz).sqrt();
        if self.ragged != 0 {
            d += self.r * 0.35 * value((x * 1.3) as f32, (z * 1.3) as f32, self.ragged) as f64
                + self.r * 0.15 * value((x * 4.0) as f32, (z * 4.0) as f32, self.ragged ^ 1) as f64;
        }
        let k = ((self.r + self.soft * 0.5 - d) / self.soft.max(1e-6)).clamp(0.0, 1.0) as f32;
        self.strength * k * k * (3.0 - 2.0 * k)
    }
}

/// Light reaching a ground point: (sky-light factor, sun visibility), from the casters.
#[inline]
pub fn ground_light(casters: &[&Caster], x: f64, z: f64) -> (f32, f32) {
    let mut ao = 1.0f32;
    let mut sun_occ = 0.0f32;
    for c in casters {
        let o = c.occlusion(x, z);
        if o > 0.0 {
            match c.kind {
                CasterKind::Ambient => ao *= 1.0 - o,
                CasterKind::Sun => sun_occ = sun_occ.max(o),
            }
        }
    }
    (ao, 1.0 - sun_occ)
}

#[inline]
fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

#[inline]
fn scale(a: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Unit blocks (bricks, stones, slabs) of size `bw` x `bh` in running bond: per-block tone
/// variation in -1..1 and joint coverage 0..1, both averaged out under wide footprints.
#[inline]
fn blocks(x: f32, z: f32, bw: f32, bh: f32, joint: f32, fp: f32, seed: u32) -> (f32, f32) {
    let row = (z / bh).floor();
    let off = if (row as i32) & 1 == 1 { bw * 0.5 } else { 0.0 };
    let col = ((x + off) / bw).floor();
    let tone = hash_unit(hash2(col as i32, row as i32, seed));
    let k = (fp / bh.min(bw)).clamp(0.0, 1.0);
    let jx = 1.0 - square_wave(x + off + joint * 0.5, bw, bw - joint, fp);
    let jz = 1.0 - square_wave(z + joint * 0.5, bh, bh - joint, fp);
    let j = jx.max(jz);
    (tone * (1.0 - k), j)
}

/// Surface colour of the ground at road point (x, z) and whether it is drivable road.
/// `fp` is the pixel footprint (max of across and along), `fpx` the footprint across the
/// road, `fpz` along it.
pub fn surface(scene: &Scene, x: f64, z: f64, fpx: f32, fpz: f32) -> ([f32; 3], bool) {
    let fp = fpx.max(fpz);
    let xf = x as f32;
    let zf = z as f32;
    let ax = x.abs();
    let half = scene.road_half;
    let seed = scene.seed;
    if ax < half {
        return (road_surface(scene, xf, zf, fpx, fpz, fp), true);
    }
    let side = &scene.sides[usize::from(x > 0.0)];
    let d = (ax - half) as f32; // distance from the road edge
    let grain = fbm(xf, zf, seed ^ 0x51, 0.4, 4, 0.6, fp);
    if d < side.curb_w {
        // Kerb stones, with joints every metre and a dark gutter line at the road side.
        let mut c = scale(side.curb_colour, 1.0 + 0.08 * grain);
        let joint = 1.0 - square_wave(zf + 0.01, 1.0, 0.985, fpz);
        c = scale(c, 1.0 - 0.35 * joint);
        let edge = band(d, 0.0, 0.025, fpx);
        return (scale(c, 1.0 - 0.5 * edge), false);
    }
    let d = d - side.curb_w;
    if d < side.sidewalk_w {
        let c = match side.sidewalk {
            SideKind::Bricks => {
                let (tone, j) = blocks(zf, xf, 0.2, 0.1, 0.012, fp, seed ^ 0x77);
                let c = scale(side.sidewalk_colour, 1.0 + 0.12 * tone + 0.06 * grain);
                scale(c, 1.0 - 0.3 * j)
            }
            SideKind::Slabs => {
                let (tone, j) = blocks(zf, xf, 0.4, 0.4, 0.01, fp, seed ^ 0x78);
                let c = scale(side.sidewalk_colour, 1.0 + 0.05 * tone + 0.08 * grain);
                scale(c, 1.0 - 0.35 * j)
            }
            SideKind::Asphalt => scale(side.sidewalk_colour, 1.0 + 0.12 * grain),
        };
        return (c, false);
    }
    let c = match side.verge {
        Verge::Grass => {
            let big = fbm(xf, zf, seed ^ 0x90, 4.0, 3, 0.5, fp);
            let blades = fbm(xf, zf, seed ^ 0x91, 0.1, 3, 0.6, fp);
            let dry = [0.36, 0.33, 0.2];
            let c = mix(side.verge_colour, dry, (0.3 + 0.5 * big).clamp(0.0, 1.0));
            scale(c, 1.0 + 0.25 * blades + 0.1 * grain)
        }
        Verge::Pavement => {
            let (tone, j) = blocks(zf, xf, 0.3, 0.3, 0.01, fp, seed ^ 0x79);
            let c = scale(side.verge_colour, 1.0 + 0.06 * tone + 0.08 * grain);
            scale(c, 1.0 - 0.25 * j)
        }
    };
    (c, false)
}

fn road_surface(scene: &Scene, x: f32, z: f32, fpx: f32, fpz: f32, fp: f32) -> [f32; 3] {
    let seed = scene.seed;
    let tc = scene.texture_contrast;
    // Multi-scale asphalt: large tone drift, mid blotches, fine aggregate grain.
    let large = fbm(x, z, seed, 12.0, 3, 0.5, fp);
    let mid = fbm(x, z, seed ^ 0x11, 1.2, 3, 0.55, fp);
    let grain = fbm(x, z, seed ^ 0x22, 0.08, 3, 0.7, fp);
    let mut k = 1.0 + tc * (0.09 * large + 0.07 * mid + 0.16 * grain);
    // Wheel tracks: slightly darker, polished bands.
    for &t in &scene.tracks {
        let q = (x - t) / 0.4;
        k *= 1.0 - 0.05 * (-q * q).exp();
    }
    let mut c = scale(scene.asphalt, k);
    // Paved stretch.
    if let Some((z0, z1)) = scene.paved {
        if z > z0 && z < z1 {
            let (tone, j) = blocks(x, z, 0.16, 0.12, 0.015, fp, seed ^ 0x33);
            let stone = scale(scene.paved_colour, 1.0 + 0.15 * tone + 0.08 * grain);
            let edge = band(z, (z0 + z1) * 0.5, (z1 - z0) * 0.5, fpz);
            c = mix(c, scale(stone, 1.0 - 0.35 * j), edge);
        }
    }
    // Repair patches.
    for p in &scene.patches {
        if z > p.z0 - 1.0 && z < p.z1 + 1.0 {
            let cov = band(x, (p.x0 + p.x1) * 0.5, (p.x1 - p.x0) * 0.5, fpx)
                * band(z, (p.z0 + p.z1) * 0.5, (p.z1 - p.z0) * 0.5, fpz);
            if cov > 0.0 {
                let pc = scale(c, p.tone);
                c = mix(c, pc, cov);
            }
        }
    }
    // Tar seams: thin dark wiggly lines.
    for s in &scene.seams {
        let (along, across) = if s.transverse { (x, z) } else { (z, x) };
        if along < s.from || along > s.to {
            continue;
        }
        let wig = 0.05 * value(along * 0.7, s.pos, seed ^ 0x44);
        let cov = band(
            across,
            s.pos + wig,
            s.half_w,
            if s.transverse { fpz } else { fpx },
        );
        if cov > 0.0 {
            c = scale(c, 1.0 - 0.55 * cov);
        }
    }
    // Cracks: thin lines along the zero set of a noise field, only in cracked areas.
    if scene.crack_density > 0.0 {
        let area = value(x / 9.0, z / 9.0, seed ^ 0x55);
        if area > 1.0 - 1.4 * scene.crack_density {
            let n = fbm(x, z, seed ^ 0x66, 1.5, 3, 0.5, fp * 0.25);
            // Noise gradient is about 1.3 / wavelength; convert the crack width to noise units.
            let g = 1.3 / 1.5;
            let cov = band(n, 0.0, 0.003 * g, fp * g) * band_weight(0.4, fp).max(0.15);
            c = scale(c, 1.0 - 0.45 * cov);
        }
    }
    // Manhole covers.
    for m in &scene.manholes {
        let dx = x - m.0;
        let dz = z - m.1;
        if dx.abs() > m.2 + 0.1 || dz.abs() > m.2 + 0.1 {
            continue;
        }
        let r = (dx * dx + dz * dz).sqrt();
        let cov = band(r, 0.0, m.2, fp);
        if cov > 0.0 {
            let grid =
                square_wave(dx + 1.0, 0.06, 0.02, fp).max(square_wave(dz + 1.0, 0.06, 0.02, fp));
            let iron = scale([0.2, 0.2, 0.21], 1.0 - 0.35 * grid);
            let rim = band(r, m.2 - 0.03, 0.03, fp);
            c = mix(c, mix(iron, [0.3, 0.3, 0.3], rim), cov);
        }
    }
    // Paint: centre line, edge lines, zebra crossing; worn by noise.
    let mut paint = 0.0f32;
    let lh = scene.line_half;
    if let Some(dashed) = scene.centre_line {
        let mut cov = band(x, 0.0, lh, fpx);
        if dashed && cov > 0.0 {
            cov *= square_wave(z, scene.dash_len + scene.dash_gap, scene.dash_len, fpz);
        }
        paint = paint.max(cov);
    }
    if scene.edge_lines {
        let e = scene.road_half as f32 - 0.3;
        paint = paint.max(band(x, e, lh, fpx)).max(band(x, -e, lh, fpx));
    }
    if let Some((z0, len)) = scene.zebra {
        let zc = band(z, z0 + len * 0.5, len * 0.5, fpz);
        if zc > 0.0 {
            let inside = band(x, 0.0, scene.road_half as f32 - 0.5, fpx);
            paint = paint.max(zc * inside * square_wave(x + 0.25, 1.0, 0.5, fpx));
        }
    }
    if paint > 0.0 {
        let wear = fbm(x, z, seed ^ 0x88, 0.5, 3, 0.6, fp);
        let keep = (1.0 - scene.wear * (0.6 + 0.8 * wear)).clamp(0.2, 1.0);
        let pc = scale(scene.paint, 1.0 + 0.05 * grain);
        c = mix(c, pc, paint * keep);
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caster_occludes_inside_and_fades_outside() {
        let c = Caster::sun([0.0, 10.0], [0.0, 12.0], 0.5, 0.2, 0.8);
        assert!((c.occlusion(0.0, 11.0) - 0.8).abs() < 1e-6);
        assert_eq!(c.occlusion(2.0, 11.0), 0.0);
        assert_eq!(c.occlusion(0.0, 20.0), 0.0);
        let (ao, sun) = ground_light(&[&c], 0.0, 11.0);
        assert!((ao - 1.0).abs() < 1e-6 && (sun - 0.2).abs() < 1e-6);
    }

    #[test]
    fn blocks_average_under_a_wide_footprint() {
        let (tone, _) = blocks(0.33, 0.71, 0.2, 0.1, 0.01, 5.0, 3);
        assert_eq!(tone, 0.0);
    }
}
