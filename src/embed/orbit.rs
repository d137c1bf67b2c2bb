//! An orbiting camera: the eye on a sphere around a target, steered by yaw and pitch angles, as
//! a viewer's mouse drag or a game's camera rig moves it.

use foley_engine::glam::Vec3;
use foley_engine::scene::Transform;

/// Largest pitch, radians: the eye stays off the poles, where "up" is undefined.
const MAX_PITCH: f32 = 1.5;

/// The eye at `target + distance (cos p sin y, sin p, cos p cos y)`, looking at `target` with +Y
/// up: yaw y about +Y (0 on +Z), pitch p above the target's horizontal plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// The point looked at, metres.
    pub target: Vec3,
    /// Yaw about +Y, radians.
    pub yaw: f32,
    /// Pitch, radians, in [-1.5, 1.5].
    pub pitch: f32,
    /// Eye to target, metres (> 0).
    pub distance: f32,
}

impl Orbit {
    /// The orbit through `eye` around `target` (distinct points).
    #[must_use]
    pub fn through(eye: Vec3, target: Vec3) -> Self {
        let offset = eye - target;
        let distance = offset.length().max(f32::MIN_POSITIVE);
        Self {
            target,
            yaw: offset.x.atan2(offset.z),
            pitch: (offset.y / distance)
                .clamp(-1.0, 1.0)
                .asin()
                .clamp(-MAX_PITCH, MAX_PITCH),
            distance,
        }
    }

    /// The eye's position, metres.
    #[must_use]
    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * Vec3::new(cp * sy, sp, cp * cy)
    }

    /// Turns the eye by `yaw` and `pitch` radians (pitch clamped short of the poles).
    pub fn rotate(&mut self, yaw: f32, pitch: f32) {
        self.yaw = (self.yaw + yaw).rem_euclid(std::f32::consts::TAU);
        self.pitch = (self.pitch + pitch).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Scales the distance by `factor` (> 0; 1 keeps it).
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.distance * factor).max(1e-4);
        }
    }

    /// The camera's transform (world space: a camera without a parent).
    #[must_use]
    pub fn transform(&self) -> Transform {
        Transform::looking_at(self.eye(), self.target, Vec3::Y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn through_an_eye_gives_that_eye_back_and_rotation_keeps_the_distance() {
        let (eye, target) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.5, -1.0, 0.0));
        let mut orbit = Orbit::through(eye, target);
        assert!(orbit.eye().distance(eye) < 1e-5, "{}", orbit.eye());
        orbit.rotate(0.7, -0.2);
        assert!((orbit.eye().distance(target) - eye.distance(target)).abs() < 1e-5);
        // The transform looks at the target: -Z of its rotation points there.
        let t = orbit.transform();
        let forward = t.rotation * Vec3::NEG_Z;
        assert!(forward.dot((target - orbit.eye()).normalize()) > 1.0 - 1e-6);
    }
}
