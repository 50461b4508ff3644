//! The camera: from the scene's `[render]` keys, or framed on the terrain; an optional orbit
//! about the target over the run. Everything is in local coordinates (metres from the terrain's
//! lower-left corner, z up, heights times the vertical exaggeration).

use crate::scene::Scene;
use glam::{DVec3, Mat4, Vec3};

/// Where the camera is at one moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    /// Vertical field of view (radians).
    pub fov_y: f64,
    pub near: f64,
    pub far: f64,
}

impl Camera {
    pub fn view(&self) -> Mat4 {
        // Looking straight down, north is up in the frame.
        let fwd = (self.target - self.eye).normalize();
        let up = if fwd.cross(DVec3::Z).length() < 1e-6 {
            Vec3::Y
        } else {
            Vec3::Z
        };
        Mat4::look_at_rh(self.eye.as_vec3(), self.target.as_vec3(), up)
    }

    /// Right-handed perspective with depth in [0, 1].
    pub fn proj(&self, aspect: f64) -> Mat4 {
        Mat4::perspective_rh(
            self.fov_y as f32,
            aspect as f32,
            self.near as f32,
            self.far as f32,
        )
    }

    /// Pixels per metre at unit view depth, for an image `height` pixels tall.
    pub fn focal_px(&self, height: u32) -> f64 {
        0.5 * height as f64 / (0.5 * self.fov_y).tan()
    }
}

/// How far back along `back` (a unit vector from the target towards the eye) the eye must be
/// for every one of `points` to be in the frame, with a 5 % margin.
fn fit_distance(points: &[DVec3], target: DVec3, back: DVec3, fov_y: f64, aspect: f64) -> f64 {
    let fwd = -back;
    let right = fwd.cross(DVec3::Z).normalize();
    let up = right.cross(fwd);
    let (tv, th) = ((0.5 * fov_y).tan(), (0.5 * fov_y).tan() * aspect);
    let d = points
        .iter()
        .map(|p| {
            let q = *p - target;
            let (x, y, z) = (q.dot(right), q.dot(up), q.dot(fwd));
            (x.abs() / th - z).max(y.abs() / tv - z)
        })
        .fold(1e-3, f64::max);
    1.05 * d
}

/// The camera over a run: a start pose and the angle it turns about the target by the end.
#[derive(Debug, Clone, Copy)]
pub struct CameraRig {
    start: Camera,
    /// Radians about the vertical through the target, over the run.
    orbit: f64,
}

impl CameraRig {
    /// The scene's camera, or one framed on the terrain: looking at its middle from the
    /// south-south-west, 35° above the horizon, far enough back that all of it is in view.
    pub fn for_scene(scene: &Scene, aspect: f64) -> CameraRig {
        let r = &scene.spec.render;
        let t = &scene.terrain;
        let ex = r.exaggeration;
        let (zmin, zmax) = t.min_max();
        let (w, h) = (t.width(), t.height());
        let local = |p: [f64; 3]| DVec3::new(p[0] - t.origin.x, p[1] - t.origin.y, p[2] * ex);
        let target =
            r.target
                .map(local)
                .unwrap_or(DVec3::new(0.5 * w, 0.5 * h, 0.5 * (zmin + zmax) * ex));
        let fov_y = r.fov.to_radians();
        // The terrain box, with room above it for water and obstacles.
        let top = zmax + r.obstacle_height.max(0.05 * (zmax - zmin));
        let corners: Vec<DVec3> = [0.0, w]
            .into_iter()
            .flat_map(|x| {
                [0.0, h]
                    .into_iter()
                    .flat_map(move |y| [zmin, top].map(|z| DVec3::new(x, y, z * ex)))
            })
            .collect();
        let eye = r.eye.map(local).unwrap_or_else(|| {
            let (az, el) = (200f64.to_radians(), 35f64.to_radians());
            let back = DVec3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin());
            target + fit_distance(&corners, target, back, fov_y, aspect) * back
        });
        let radius = corners
            .iter()
            .map(|c| c.distance(target))
            .fold(0.0, f64::max)
            .max(1e-3);
        let d = eye.distance(target);
        CameraRig {
            start: Camera {
                eye,
                target,
                fov_y,
                near: (d - 1.5 * radius).max(d * 1e-3).max(1e-3),
                far: d + 1.5 * radius,
            },
            orbit: r.orbit.to_radians(),
        }
    }

    /// A fixed camera (tests).
    pub fn fixed(camera: Camera) -> CameraRig {
        CameraRig {
            start: camera,
            orbit: 0.0,
        }
    }

    /// The camera when the fraction `f` (0 … 1) of the run has passed.
    pub fn at(&self, f: f64) -> Camera {
        let a = self.orbit * f.clamp(0.0, 1.0);
        let c = self.start;
        let r = c.eye - c.target;
        let (s, k) = a.sin_cos();
        let turned = DVec3::new(k * r.x - s * r.y, s * r.x + k * r.y, r.z);
        Camera {
            eye: c.target + turned,
            ..c
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_looking_straight_down_has_a_finite_view() {
        let c = Camera {
            eye: DVec3::new(5.0, 5.0, 100.0),
            target: DVec3::new(5.0, 5.0, 0.0),
            fov_y: 0.7,
            near: 1.0,
            far: 200.0,
        };
        assert!(c.view().is_finite());
    }

    #[test]
    fn an_orbit_keeps_the_distance_and_height_and_turns_by_its_angle() {
        let rig = CameraRig {
            start: Camera {
                eye: DVec3::new(10.0, 0.0, 5.0),
                target: DVec3::ZERO,
                fov_y: 0.7,
                near: 0.1,
                far: 100.0,
            },
            orbit: std::f64::consts::FRAC_PI_2,
        };
        let c = rig.at(1.0);
        assert!(
            (c.eye - DVec3::new(0.0, 10.0, 5.0)).length() < 1e-12,
            "{c:?}"
        );
        assert_eq!(rig.at(0.0), rig.start);
    }
}
