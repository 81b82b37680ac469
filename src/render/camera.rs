//! Cameras: the three standard views (front, profile, three-quarter) framing the head, and the
//! orbit camera (yaw, pitch, distance around a target) the player turns with the mouse.
//!
//! World space is the bite-plane frame in mm (x to the speaker's left, y up, z forward), so yaw 0
//! looks at the face from the front and yaw +90° looks at the speaker's left cheek.

use glam::{Mat4, Vec3};

/// A standard view of the head.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum View {
    #[default]
    Front,
    /// From the speaker's left side.
    Profile,
    /// 35° round towards the speaker's left, slightly from above.
    ThreeQuarter,
}

impl View {
    pub const ALL: [View; 3] = [View::Front, View::Profile, View::ThreeQuarter];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            View::Front => "front",
            View::Profile => "profile",
            View::ThreeQuarter => "three-quarter",
        }
    }

    pub fn from_name(name: &str) -> Option<View> {
        View::ALL.into_iter().find(|v| v.name() == name)
    }

    /// (yaw, pitch) in radians.
    fn angles(self) -> (f32, f32) {
        match self {
            View::Front => (0.0, 0.0),
            View::Profile => (90f32.to_radians(), 0.0),
            View::ThreeQuarter => (35f32.to_radians(), 8f32.to_radians()),
        }
    }
}

/// An orbit camera: it looks at `target` from `distance` mm away, turned by `yaw` about the
/// vertical and raised by `pitch`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub target: Vec3,
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

impl Camera {
    /// The standard `view` framing a head whose bounds (mm) are given, with a small margin.
    pub fn framing(view: View, bounds: ([f32; 3], [f32; 3])) -> Camera {
        let (lo, hi) = (Vec3::from(bounds.0), Vec3::from(bounds.1));
        let centre = (lo + hi) * 0.5;
        let half = (hi - lo) * 0.5;
        let (yaw, pitch) = view.angles();
        let fov_y = 25f32.to_radians();
        let mut cam = Camera {
            target: centre,
            yaw,
            pitch,
            distance: 1.0,
            fov_y,
        };
        // Fit the box's corners as seen along this camera's axes (an aspect of 1).
        let (right, up, back) = cam.axes();
        let tan = (fov_y * 0.5).tan();
        let mut distance: f32 = 0.0;
        for i in 0..8 {
            let corner = Vec3::new(
                if i & 1 == 0 { -half.x } else { half.x },
                if i & 2 == 0 { -half.y } else { half.y },
                if i & 4 == 0 { -half.z } else { half.z },
            );
            let (x, y, z) = (corner.dot(right), corner.dot(up), corner.dot(back));
            distance = distance.max(x.abs().max(y.abs()) * 1.08 / tan + z);
        }
        cam.distance = distance.max(1.0);
        cam
    }

    /// Right, up and backward (towards the eye) unit vectors.
    pub fn axes(&self) -> (Vec3, Vec3, Vec3) {
        let back = Vec3::new(
            self.yaw.sin() * self.pitch.cos(),
            self.pitch.sin(),
            self.yaw.cos() * self.pitch.cos(),
        );
        let right = Vec3::Y.cross(back).normalize();
        let up = back.cross(right);
        (right, up, back)
    }

    pub fn eye(&self) -> Vec3 {
        self.target + self.axes().2 * self.distance
    }

    /// View-projection matrix for a target of this aspect (width / height), depth 0..1.
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let view = glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y);
        let near = (self.distance * 0.2).max(1.0);
        let far = self.distance * 3.0 + 100.0;
        let proj = glam::camera::rh::proj::directx::perspective(self.fov_y, aspect, near, far);
        proj * view
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_look_from_where_they_say() {
        let b = ([-80.0, -90.0, -180.0], [80.0, 140.0, 20.0]);
        let front = Camera::framing(View::Front, b);
        assert!(front.eye().z > 20.0 && front.eye().x.abs() < 1e-3);
        let profile = Camera::framing(View::Profile, b);
        assert!(profile.eye().x > 80.0 && (profile.eye().z - profile.target.z).abs() < 1e-3);
        // The whole box projects inside the frame.
        let m = front.view_proj(1.0);
        for i in 0..8 {
            let c = Vec3::new(
                [b.0[0], b.1[0]][i & 1],
                [b.0[1], b.1[1]][(i >> 1) & 1],
                [b.0[2], b.1[2]][(i >> 2) & 1],
            );
            let p = m.project_point3(c);
            assert!(
                p.x.abs() <= 1.0 && p.y.abs() <= 1.0 && (0.0..=1.0).contains(&p.z),
                "{p}"
            );
        }
    }

    #[test]
    fn names_round_trip() {
        for v in View::ALL {
            assert_eq!(View::from_name(v.name()), Some(v));
        }
    }
}
