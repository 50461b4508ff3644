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

/// The camera over a run: a start pose and the angle it turns about the target by the end, or
/// a keyframed path.
#[derive(Debug, Clone)]
pub struct CameraRig {
    start: Camera,
    /// Radians about the vertical through the target, over the run.
    orbit: f64,
    /// (fraction of the run, eye, target), in order; empty: the start pose and its orbit.
    path: Vec<(f64, DVec3, DVec3)>,
    /// The terrain box's centre and the radius of a sphere holding it, for a path camera's
    /// near and far planes.
    bounds: (DVec3, f64),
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
        let centre = corners.iter().copied().sum::<DVec3>() / corners.len() as f64;
        let box_radius = corners
            .iter()
            .map(|c| c.distance(centre))
            .fold(1e-3, f64::max);
        let end = scene.spec.time.end.max(1e-12);
        let path = r
            .keyframe
            .iter()
            .map(|k| (k.t / end, local(k.eye), local(k.target)))
            .collect();
        CameraRig {
            path,
            bounds: (centre, box_radius),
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
            path: vec![],
            bounds: (camera.target, 1.0),
        }
    }

    /// The camera when the fraction `f` (0 … 1) of the run has passed.
    pub fn at(&self, f: f64) -> Camera {
        if let Some(c) = self.on_path(f) {
            return c;
        }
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

impl CameraRig {
    /// The keyframed camera at `f`, if there is a path.
    fn on_path(&self, f: f64) -> Option<Camera> {
        let p = &self.path;
        let first = p.first()?;
        let (eye, target) = match p.iter().position(|k| k.0 > f) {
            None => (p[p.len() - 1].1, p[p.len() - 1].2),
            Some(0) => (first.1, first.2),
            Some(k) => {
                let (a, b) = (p[k - 1], p[k]);
                let s = (f - a.0) / (b.0 - a.0);
                (a.1.lerp(b.1, s), a.2.lerp(b.2, s))
            }
        };
        let (centre, radius) = self.bounds;
        let d = eye.distance(centre);
        let far = d + radius;
        Some(Camera {
            eye,
            target,
            fov_y: self.start.fov_y,
            near: (d - radius).max(far * 1e-4),
            far,
        })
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
    fn a_keyframed_camera_passes_through_its_keys_and_holds_outside_them() {
        let key = |f: f64, x: f64| (f, DVec3::new(x, 0.0, 10.0), DVec3::new(x, 5.0, 0.0));
        let mut rig = CameraRig::fixed(Camera {
            eye: DVec3::new(0.0, -10.0, 10.0),
            target: DVec3::ZERO,
            fov_y: 0.7,
            near: 0.1,
            far: 100.0,
        });
        rig.path = vec![key(0.2, 0.0), key(0.6, 40.0)];
        assert_eq!(rig.at(0.0).eye, rig.at(0.2).eye);
        let near = |a: DVec3, b: DVec3| (a - b).length() < 1e-9;
        assert!(near(rig.at(0.4).eye, DVec3::new(20.0, 0.0, 10.0)));
        assert!(near(rig.at(0.4).target, DVec3::new(20.0, 5.0, 0.0)));
        assert_eq!(rig.at(1.0).eye, DVec3::new(40.0, 0.0, 10.0));
        let c = rig.at(0.5);
        assert!(c.near > 0.0 && c.far > c.near && c.view().is_finite());
    }

    #[test]
    fn an_orbit_keeps_the_distance_and_height_and_turns_by_its_angle() {
        let mut rig = CameraRig::fixed(Camera {
            eye: DVec3::new(10.0, 0.0, 5.0),
            target: DVec3::ZERO,
            fov_y: 0.7,
            near: 0.1,
            far: 100.0,
        });
        rig.orbit = std::f64::consts::FRAC_PI_2;
        let c = rig.at(1.0);
        assert!(
            (c.eye - DVec3::new(0.0, 10.0, 5.0)).length() < 1e-12,
            "{c:?}"
        );
        assert_eq!(rig.at(0.0), rig.start);
    }
}
