//! The scene's radiometric products checked before a render (issue 15, item 3): every light's
//! `I_p` (colour times intensity, already multiplied out), every emission `L_e`, the ambient
//! `I_a` and the depth cue's colour must be finite and at most [`MAX_RADIOMETRIC`] per channel,
//! so no product of the illumination equation can overflow f32 and no image holds a NaN or an
//! infinity. Factors are checked where they are parsed; this checks what they multiply to.

use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use glam::Vec3;

use super::{Ambient, DepthCue, DirectionalLight, Material, PointLight, WarnLight};

/// Largest radiometric value per channel (W/sr, W/m^2 or W/(sr m^2)) a scene may hold.
///
/// Why this bound: the largest gain the equation applies to `I_p` is the `1/d^2` attenuation at
/// its smallest distance (1e-6 m, so 1e12), and up to ~1e6 terms are summed; 1e18 x 1e12 x 1e6
/// = 1e36 stays below f32's 3.4e38. The Sun seen as a directional light is 1.4e3 W/m^2 and its
/// radiance 2e7 W/(sr m^2), far inside it.
pub const MAX_RADIOMETRIC: f32 = 1e18;

/// What is wrong with a value, or `None` if it is within range.
fn out_of_range(value: Vec3) -> Option<String> {
    if !value.is_finite() {
        Some(format!(
            "is {value}: not finite (its factors multiply out of f32's range)"
        ))
    } else if value.min_element() < 0.0 {
        Some(format!("is {value}: negative"))
    } else if value.max_element() > MAX_RADIOMETRIC {
        Some(format!(
            "is {value}: above {MAX_RADIOMETRIC:e} per channel, where the illumination \
             equation's products could overflow"
        ))
    } else {
        None
    }
}

/// `kind "name"` of an entity, for messages.
fn label(kind: &str, name: Option<&Name>) -> String {
    match name {
        Some(name) => format!("{kind} {:?}", name.as_str()),
        None => kind.to_owned(),
    }
}

/// Checks every radiometric product of the world; the message names the element and value.
pub fn check_radiometry(world: &mut World) -> Result<(), String> {
    let fail = |what: String, why: String| Err(format!("{what}: {why}"));
    for (light, name) in world.query::<(&PointLight, Option<&Name>)>().iter(world) {
        if let Some(why) = out_of_range(light.intensity) {
            return fail(label("point light", name) + " intensity (I_p)", why);
        }
    }
    for (light, name) in world.query::<(&WarnLight, Option<&Name>)>().iter(world) {
        if let Some(why) = out_of_range(light.intensity) {
            return fail(label("spot light", name) + " intensity (I_p)", why);
        }
    }
    for (light, name) in world
        .query::<(&DirectionalLight, Option<&Name>)>()
        .iter(world)
    {
        if let Some(why) = out_of_range(light.irradiance) {
            return fail(label("directional light", name) + " irradiance", why);
        }
    }
    for (material, name) in world.query::<(&Material, Option<&Name>)>().iter(world) {
        let what = || match (material.name.is_empty(), name) {
            (false, _) => format!("material {:?}", material.name),
            (true, name) => label("material of", name),
        };
        if let Some(why) = out_of_range(material.emission) {
            return fail(what() + " emission (L_e)", why);
        }
    }
    if let Some(ambient) = world.get_resource::<Ambient>()
        && let Some(why) = out_of_range(ambient.0)
    {
        return fail("scene ambient (I_a)".to_owned(), why);
    }
    if let Some(cue) = world.get_resource::<DepthCue>()
        && let Some(why) = out_of_range(cue.color)
    {
        return fail("scene depth_cue color (I_dc)".to_owned(), why);
    }
    Ok(())
}

/// The first pixel of `color` (row-major, `width` wide) that is not finite, as `(x, y, value)`:
/// the last guard before an image is written.
#[must_use]
pub fn first_non_finite(color: &[Vec3], width: u32) -> Option<(u32, u32, Vec3)> {
    let width = width.max(1) as usize;
    color
        .iter()
        .position(|c| !c.is_finite())
        .map(|i| ((i % width) as u32, (i / width) as u32, color[i]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Attenuation;

    fn point(intensity: Vec3) -> PointLight {
        PointLight {
            intensity,
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        }
    }

    #[test]
    fn products_are_checked_not_only_factors() {
        let mut world = World::new();
        assert!(check_radiometry(&mut world).is_ok());
        // 1e38 x 10 is infinite in f32: refused, naming the light.
        world.spawn((
            Name::new("key"),
            point(Vec3::new(1e38, 1e38, 1e38) * Vec3::new(10.0, 1.0, 1.0)),
        ));
        let e = check_radiometry(&mut world).unwrap_err();
        assert!(
            e.contains("point light \"key\"") && e.contains("not finite"),
            "{e}"
        );

        let mut world = World::new();
        world.spawn(Material {
            name: "sun".into(),
            emission: Vec3::splat(1e38),
            ..Material::default()
        });
        let e = check_radiometry(&mut world).unwrap_err();
        assert!(
            e.contains("material \"sun\" emission") && e.contains("above"),
            "{e}"
        );

        let mut world = World::new();
        world.insert_resource(Ambient(Vec3::new(0.1, f32::NAN, 0.1)));
        assert!(
            check_radiometry(&mut world)
                .unwrap_err()
                .contains("ambient")
        );

        let mut world = World::new();
        world.spawn(point(Vec3::splat(MAX_RADIOMETRIC)));
        assert!(
            check_radiometry(&mut world).is_ok(),
            "the bound itself is allowed"
        );
    }

    #[test]
    fn the_first_non_finite_pixel_is_named() {
        let mut color = vec![Vec3::ONE; 12];
        assert_eq!(first_non_finite(&color, 4), None);
        color[6] = Vec3::new(0.0, f32::INFINITY, 0.0);
        color[9] = Vec3::NAN;
        let (x, y, v) = first_non_finite(&color, 4).unwrap();
        assert_eq!((x, y), (2, 1));
        assert!(v.y.is_infinite());
    }
}
