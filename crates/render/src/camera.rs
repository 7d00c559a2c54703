//! A pinhole camera.

use irv_sh::glam::{Mat4, Vec3, Vec4};

/// A perspective camera looking from `eye` at `target`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Position.
    pub eye: Vec3,
    /// The point at the image centre.
    pub target: Vec3,
    /// The world's up direction (the image's up, made orthogonal to the view).
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y_degrees: f32,
}

impl Camera {
    /// A camera looking at `target` from `eye`, +y up, 60° vertical field of view.
    pub fn look_at(eye: Vec3, target: Vec3) -> Self {
        Self {
            eye,
            target,
            up: Vec3::Y,
            fov_y_degrees: 60.0,
        }
    }

    /// The default view of a box (the volume's bounds): from inside it, near the middle
    /// of its -z face and a little above the centre, looking towards +z. Rooms are
    /// closed, so a view from outside would see walls only.
    pub fn inside(min: Vec3, max: Vec3) -> Self {
        let c = 0.5 * (min + max);
        let e = max - min;
        let eye = Vec3::new(c.x, c.y + 0.1 * e.y, min.z + 0.04 * e.z);
        let target = Vec3::new(c.x, c.y, max.z);
        Self {
            fov_y_degrees: 65.0,
            ..Self::look_at(eye, target)
        }
    }

    /// Checks that the camera defines a view: finite, `eye` ≠ `target`, `up` not along
    /// the view, field of view in (0, 180).
    pub fn is_valid(&self) -> bool {
        let fwd = self.target - self.eye;
        self.eye.is_finite()
            && self.target.is_finite()
            && self.up.is_finite()
            && fwd.length() > 1e-6
            && fwd.normalize().cross(self.up.normalize_or_zero()).length() > 1e-4
            && self.fov_y_degrees > 0.0
            && self.fov_y_degrees < 180.0
    }

    /// World to clip space for an image of `aspect` = width / height (wgpu's depth range
    /// [0, 1]; near plane at 1 cm, far at 10 km).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        // Right-handed view (camera looks down -z), written out: this glam has no
        // `look_at_rh` / `perspective_rh`.
        let f = (self.target - self.eye).normalize();
        let s = f.cross(self.up).normalize();
        let u = s.cross(f);
        let view = Mat4::from_cols(
            Vec4::new(s.x, u.x, -f.x, 0.0),
            Vec4::new(s.y, u.y, -f.y, 0.0),
            Vec4::new(s.z, u.z, -f.z, 0.0),
            Vec4::new(-s.dot(self.eye), -u.dot(self.eye), f.dot(self.eye), 1.0),
        );
        let (near, far) = (0.01f32, 1.0e4f32);
        let t = 1.0 / (0.5 * self.fov_y_degrees.to_radians()).tan();
        let r = far / (near - far);
        let proj = Mat4::from_cols(
            Vec4::new(t / aspect, 0.0, 0.0, 0.0),
            Vec4::new(0.0, t, 0.0, 0.0),
            Vec4::new(0.0, 0.0, r, -1.0),
            Vec4::new(0.0, 0.0, r * near, 0.0),
        );
        proj * view
    }
}
