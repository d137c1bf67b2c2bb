//! Atmospheric attenuation, depth cueing (FvDFH 16.1.3): `I' = s_o I + (1 - s_o) I_dc`.

use glam::Vec3;

use crate::scene::DepthCue;

/// The scale s_o at distance `d` from the eye along the view axis: `s_f` nearer than z_f, `s_b`
/// beyond z_b, linear between (distances, so "nearer" is smaller d).
#[must_use]
#[inline]
pub fn depth_cue_scale(cue: &DepthCue, d: f32) -> f32 {
    if d <= cue.zf {
        cue.sf
    } else if d >= cue.zb {
        cue.sb
    } else {
        cue.sb + (d - cue.zb) * (cue.sf - cue.sb) / (cue.zf - cue.zb)
    }
}

/// Blends `intensity` towards the depth-cue colour for a point at distance `d`.
#[must_use]
#[inline]
pub fn apply_depth_cue(cue: &DepthCue, intensity: Vec3, d: f32) -> Vec3 {
    let s = depth_cue_scale(cue, d);
    s * intensity + (1.0 - s) * cue.color
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUE: DepthCue = DepthCue {
        zf: 2.0,
        zb: 10.0,
        sf: 1.0,
        sb: 0.2,
        color: Vec3::new(0.5, 0.5, 0.6),
    };

    #[test]
    fn scale_is_piecewise_linear() {
        assert_eq!(depth_cue_scale(&CUE, 1.0), 1.0);
        assert_eq!(depth_cue_scale(&CUE, 20.0), 0.2);
        assert!((depth_cue_scale(&CUE, 6.0) - 0.6).abs() < 1e-6);
    }

    #[test]
    fn far_objects_take_the_cue_colour() {
        let i = apply_depth_cue(&CUE, Vec3::ONE, 100.0);
        assert!((i - (0.2 * Vec3::ONE + 0.8 * CUE.color)).length() < 1e-6);
        assert_eq!(apply_depth_cue(&CUE, Vec3::ONE, 0.5), Vec3::ONE);
    }
}
