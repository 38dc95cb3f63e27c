//! Pinhole camera over a flat road, in the Lost and Found geometry.
//!
//! Road frame: `x` to the right, `y` up, `z` forward along the road, the road surface is
//! `y = 0`. The camera sits at `pos` (height `pos[1]`), turned by `yaw` (positive: to the right)
//! and `pitch` (positive: looking down). Camera frame: `x` right, `y` down, `z` along the optical
//! axis; a ray's parameter `t` is its depth `z_cam`, so depths of ground, facades and objects
//! compare directly.

/// A 3-vector of the road frame.
pub type Vec3 = [f64; 3];

/// A pinhole camera placed in the road frame.
#[derive(Clone, Debug)]
pub struct Camera {
    /// Focal length in pixels.
    pub f: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row (the horizon row at zero pitch).
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera centre in the road frame.
    pub pos: Vec3,
    /// Yaw in radians.
    pub yaw: f64,
    /// Pitch in radians.
    pub pitch: f64,
    // Rows of the rotation from road-down coordinates (x, -y, z) to camera coordinates.
    r: [[f64; 3]; 3],
}

impl Camera {
    /// A camera with focal length `f` px for a `width` x `height` image, principal point at
    /// the centre column and row `cy`.
    pub fn new(f: f64, width: u32, height: u32, cy: f64, pos: Vec3, yaw: f64, pitch: f64) -> Self {
        let (sy, cyw) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        // Yaw about the vertical, then pitch about the camera x axis.
        let yaw_m = [[cyw, 0.0, -sy], [0.0, 1.0, 0.0], [sy, 0.0, cyw]];
        let pitch_m = [[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]];
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| pitch_m[i][k] * yaw_m[k][j]).sum();
            }
        }
        Self {
            f,
            cx: width as f64 * 0.5,
            cy,
            width,
            height,
            pos,
            yaw,
            pitch,
            r,
        }
    }

    /// Height of the camera above the road.
    pub fn height_m(&self) -> f64 {
        self.pos[1]
    }

    /// Camera coordinates of a road-frame point.
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        let d = [p[0] - self.pos[0], self.pos[1] - p[1], p[2] - self.pos[2]];
        let r = &self.r;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// Pixel position (column, row) and depth of a road-frame point, or `None` behind the
    /// camera.
    pub fn project(&self, p: Vec3) -> Option<(f64, f64, f64)> {
        let c = self.to_camera(p);
        if c[2] <= 1e-3 {
            return None;
        }
        Some((
            self.cx + self.f * c[0] / c[2],
            self.cy + self.f * c[1] / c[2],
            c[2],
        ))
    }

    /// Road-frame direction of the ray through pixel position (u, v), scaled so that its
    /// camera depth grows by 1 per unit of ray parameter.
    pub fn ray(&self, u: f64, v: f64) -> Vec3 {
        let a = (u - self.cx) / self.f;
        let b = (v - self.cy) / self.f;
        let r = &self.r;
        let w = [
            r[0][0] * a + r[1][0] * b + r[2][0],
            r[0][1] * a + r[1][1] * b + r[2][1],
            r[0][2] * a + r[1][2] * b + r[2][2],
        ];
        [w[0], -w[1], w[2]]
    }

    /// The row of the horizon (where rays become parallel to the road).
    pub fn horizon_row(&self) -> f64 {
        self.cy - self.f * self.pitch.tan()
    }

    /// Where the ray of pixel (u, v) meets the road: (x, z, depth), or `None` above the
    /// horizon.
    pub fn ground_hit(&self, u: f64, v: f64) -> Option<(f64, f64, f64)> {
        let d = self.ray(u, v);
        if d[1] >= -1e-9 {
            return None;
        }
        let t = self.pos[1] / -d[1];
        Some((self.pos[0] + t * d[0], self.pos[2] + t * d[2], t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn laf() -> Camera {
        Camera::new(2260.0, 2048, 1024, 400.0, [0.0, 1.2, 0.0], 0.0, 0.0)
    }

    #[test]
    fn road_point_projects_to_horizon_plus_fh_over_z() {
        let cam = laf();
        for z in [5.0, 10.0, 20.0, 50.0] {
            let (u, v, d) = cam.project([0.0, 0.0, z]).unwrap();
            assert!((u - 1024.0).abs() < 1e-9);
            assert!(
                (v - (400.0 + 2260.0 * 1.2 / z)).abs() < 1e-9,
                "z {z}: v {v}"
            );
            assert!((d - z).abs() < 1e-9);
            let (x, gz, t) = cam.ground_hit(u, v).unwrap();
            assert!(x.abs() < 1e-9 && (gz - z).abs() < 1e-6 && (t - z).abs() < 1e-6);
        }
        assert!((cam.horizon_row() - 400.0).abs() < 1e-9);
        assert!(cam.ground_hit(100.0, 399.0).is_none());
    }

    #[test]
    fn object_height_in_pixels_is_f_h_over_z() {
        let cam = laf();
        // A 30 cm object at 50 m is about 14 px tall (Lost and Found README).
        let (_, v0, _) = cam.project([0.5, 0.0, 50.0]).unwrap();
        let (_, v1, _) = cam.project([0.5, 0.3, 50.0]).unwrap();
        assert!(((v0 - v1) - 2260.0 * 0.3 / 50.0).abs() < 1e-9);
        assert!((13.0..15.0).contains(&(v0 - v1)));
    }

    #[test]
    fn ray_and_project_agree_under_yaw_and_pitch() {
        let cam = Camera::new(1130.0, 1024, 512, 200.0, [0.3, 1.25, 7.0], 0.02, -0.01);
        for p in [[1.0, 0.0, 20.0], [-3.0, 2.0, 35.0], [0.0, 0.1, 9.0]] {
            let (u, v, t) = cam.project(p).unwrap();
            let d = cam.ray(u, v);
            for k in 0..3 {
                assert!((cam.pos[k] + t * d[k] - p[k]).abs() < 1e-9);
            }
        }
        assert!((cam.horizon_row() - (200.0 + 1130.0 * 0.01f64.tan())).abs() < 1e-9);
    }
}
