//! glTF cameras: where a viewer may start (`irv render` and `irv view` use the first).

use irv_sh::glam::{Mat4, Vec3};

/// A glTF perspective camera in world space (glTF cameras look down their node's −z,
/// with +y up).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneCamera {
    /// The node's name (or `#index`).
    pub name: String,
    /// Where it is.
    pub eye: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
    /// Unit up direction.
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub fov_y_degrees: f32,
}

/// A node's camera with the node's world transform, when it is perspective and defines
/// a view (degenerate or non-finite cameras are left out: no view to start from).
pub(crate) fn camera_in_world(
    camera: &gltf::Camera<'_>,
    world: Mat4,
    name: &str,
) -> Option<SceneCamera> {
    let gltf::camera::Projection::Perspective(p) = camera.projection() else {
        return None;
    };
    let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
    let up = world.transform_vector3(Vec3::Y).normalize_or_zero();
    let fov_y_degrees = p.yfov().to_degrees();
    let eye = world.transform_point3(Vec3::ZERO);
    (forward != Vec3::ZERO
        && up != Vec3::ZERO
        && eye.is_finite()
        && fov_y_degrees.is_finite()
        && fov_y_degrees > 0.0
        && fov_y_degrees < 180.0)
        .then(|| SceneCamera {
            name: name.to_owned(),
            eye,
            forward,
            up,
            fov_y_degrees,
        })
}
