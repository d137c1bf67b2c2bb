//! The chapter's parameters carried in glTF `extras`, under the key `"foley"` (DESIGN 6).
//!
//! Materials (`materials[i].extras.foley`), lights
//! (`extensions.KHR_lights_punctual.lights[i].extras.foley`), nodes (`nodes[i].extras.foley`)
//! and scenes (`scenes[i].extras.foley`). Every key is optional; this module only reads what is written and
//! validates it. What an absent key means (the defaults of DESIGN 6's table) is decided by the
//! importer, which knows the glTF values they fall back to.
//!
//! Parsing is strict on types and ranges: a wrong type or an out-of-range value is a
//! [`SceneError::Invalid`] naming the element and key (`materials[3] "glass" extras.foley.eta`)
//! and the value. An unknown key is a warning, not an error.

use std::path::Path;

use glam::Vec3;
use serde_json::{Map, Value};

use crate::bezier::BezierSurface;
use crate::displacement::MAX_SUBDIVIDE;
use crate::error::SceneError;
use crate::scene::{Attenuation, DepthCue, Flaps, OverflowMode, SpecularModel, TransparencyMode};
use crate::texture::{SolidKind, SolidTexture};

/// The key under `extras` that holds the chapter's parameters.
pub const KEY: &str = "foley";

/// `materials[i].extras.foley`: each field is `None` when the key is absent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MaterialExtras {
    /// `od`: diffuse colour O_d (replaces `baseColorFactor`), each channel >= 0.
    pub od: Option<Vec3>,
    /// `kd`: diffuse coefficient, >= 0.
    pub kd: Option<f32>,
    /// `ka`: ambient coefficient, >= 0.
    pub ka: Option<f32>,
    /// `ks`: specular coefficient, >= 0.
    pub ks: Option<f32>,
    /// `n`: specular exponent, >= 0.
    pub n: Option<f32>,
    /// `os`: specular colour O_s, each channel >= 0.
    pub os: Option<Vec3>,
    /// `specular`: `"phong"` or `"halfway"`.
    pub specular: Option<SpecularModel>,
    /// `kr`: weight of the mirror ray, >= 0.
    pub kr: Option<f32>,
    /// `kt`: transmission coefficient, >= 0.
    pub kt: Option<f32>,
    /// `ot`: transmission colour O_t, each channel >= 0.
    pub ot: Option<Vec3>,
    /// `eta`: index of refraction, > 0.
    pub eta: Option<f32>,
    /// `transparency`: `"interpolated"`, `"screen-door"`, `"filtered"` or `"refractive"`.
    pub transparency: Option<TransparencyMode>,
    /// `solid`: `{kind: "checker" | "wood" | "marble", scale (m, > 0, default 0.1), colors:
    /// [[r, g, b], [r, g, b]] (default black and white)}`, a solid texture of the object-space
    /// point.
    pub solid: Option<SolidTexture>,
    /// `bump`: `{texture: <index into the file's textures>, scale (metres per texel value,
    /// finite, default 1), texCoord (0 or 1, default 0)}`, Blinn's height map.
    pub bump: Option<BumpExtras>,
    /// `displacement`: `{texture, scale (mesh units per texel value, finite, default 1),
    /// texCoord (0 or 1, default 0), subdivide (0 to 6 midpoint subdivision levels, default
    /// 0)}`: the surface moved along its normal (not only its shading normal, as `bump` does).
    pub displacement: Option<DisplacementExtras>,
}

/// `bump` inside a material's `extras.foley`: the height map B = `scale` x texel (red).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BumpExtras {
    /// Index into the glTF file's `textures` (checked by the importer, which knows how many).
    pub texture: usize,
    /// Metres per unit texel value, finite.
    pub scale: f32,
    /// Texture coordinate set, 0 or 1.
    pub tex_coord: u32,
}

/// `displacement` inside a material's `extras.foley`: D = `scale` x texel (red), along the
/// normal, after `subdivide` midpoint subdivisions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DisplacementExtras {
    /// The height map, read as `bump`'s is.
    pub height: BumpExtras,
    /// Midpoint subdivision levels, 0 to [`MAX_SUBDIVIDE`].
    pub subdivide: u32,
}

/// `warn` inside a light's `extras.foley`: Warn's spotlight controls.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WarnExtras {
    /// `p`: concentration exponent, >= 0.
    pub p: Option<f32>,
    /// `cone_deg`: cone half-angle delta, degrees, in (0, 180].
    pub cone_deg: Option<f32>,
    /// `flaps`: `{ x: [min, max], y: [..], z: [..] }`, each `min <= max`.
    pub flaps: Flaps,
}

/// `extensions.KHR_lights_punctual.lights[i].extras.foley`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LightExtras {
    /// `attenuation: [c1, c2, c3]` (each >= 0): the chapter's f_att.
    pub attenuation: Option<Attenuation>,
    /// `shadows`: whether the light casts shadows.
    pub shadows: Option<bool>,
    /// `warn`: makes the light a Warn light with these controls.
    pub warn: Option<WarnExtras>,
}

/// `scenes[i].extras.foley`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SceneExtras {
    /// `ambient: [r, g, b]`: the ambient intensity I_a, each channel >= 0.
    pub ambient: Option<Vec3>,
    /// `depth_cue: { zf, zb, sf, sb, color }`: `0 < zf < zb` required; `sf` (default 1) and
    /// `sb` (default 0) in [0, 1]; `color` (default black) each channel >= 0.
    pub depth_cue: Option<DepthCue>,
    /// `overflow`: `"clamp"`, `"scale"` or `"tonemap"`.
    pub overflow: Option<OverflowMode>,
    /// `exposure`: stops (tonemap), finite.
    pub exposure: Option<f32>,
}

/// Reads a material's `extras.foley`. `extras` is the raw JSON of the material's `extras`
/// (`None` if absent); `element` names the material (`materials[3] "glass"`). Unknown keys are
/// pushed onto `warnings` (once each).
pub fn parse_material_extras(
    extras: Option<&str>,
    source: &Path,
    element: &str,
    warnings: &mut Vec<String>,
) -> Result<MaterialExtras, SceneError> {
    let Some(mut foley) = Foley::parse(extras, source, element)? else {
        return Ok(MaterialExtras::default());
    };
    let parsed = MaterialExtras {
        od: foley.color("od")?,
        kd: foley.non_negative("kd")?,
        ka: foley.non_negative("ka")?,
        ks: foley.non_negative("ks")?,
        n: foley.non_negative("n")?,
        os: foley.color("os")?,
        specular: foley.choice(
            "specular",
            &[
                ("phong", SpecularModel::Phong),
                ("halfway", SpecularModel::Halfway),
            ],
        )?,
        // A weight above 1 would amplify along every recursion level.
        kr: foley.unit_interval("kr")?,
        kt: foley.unit_interval("kt")?,
        ot: foley.color("ot")?,
        eta: foley.positive("eta")?,
        transparency: foley.choice(
            "transparency",
            &[
                ("interpolated", TransparencyMode::Interpolated),
                ("screen-door", TransparencyMode::ScreenDoor),
                ("filtered", TransparencyMode::Filtered),
                ("refractive", TransparencyMode::Refractive),
            ],
        )?,
        solid: match foley.object("solid")? {
            None => None,
            Some(mut solid) => {
                let kind = solid
                    .choice(
                        "kind",
                        &[
                            ("checker", SolidKind::Checker),
                            ("wood", SolidKind::Wood),
                            ("marble", SolidKind::Marble),
                        ],
                    )?
                    .unwrap_or_default();
                let parsed = SolidTexture {
                    kind,
                    scale: solid.positive("scale")?.unwrap_or(0.1),
                    colors: solid
                        .color_pair("colors")?
                        .unwrap_or([Vec3::ZERO, Vec3::ONE]),
                };
                solid.warn_unknown(warnings);
                Some(parsed)
            }
        },
        bump: match foley.object("bump")? {
            None => None,
            Some(mut bump) => {
                let parsed = bump.height_map()?;
                bump.warn_unknown(warnings);
                Some(parsed)
            }
        },
        displacement: match foley.object("displacement")? {
            None => None,
            Some(mut displacement) => {
                let height = displacement.height_map()?;
                let subdivide = displacement.index("subdivide")?.unwrap_or(0);
                if subdivide > MAX_SUBDIVIDE as usize {
                    return Err(displacement.invalid(
                        "subdivide",
                        format!(
                            "{subdivide} levels: at most {MAX_SUBDIVIDE} (each multiplies the \
                             triangles by 4)"
                        ),
                    ));
                }
                displacement.warn_unknown(warnings);
                Some(DisplacementExtras {
                    height,
                    subdivide: subdivide as u32,
                })
            }
        },
    };
    foley.warn_unknown(warnings);
    Ok(parsed)
}

/// Reads a light's `extras.foley` (`element` names the light,
/// `extensions.KHR_lights_punctual.lights[0] "key"`).
pub fn parse_light_extras(
    extras: Option<&str>,
    source: &Path,
    element: &str,
    warnings: &mut Vec<String>,
) -> Result<LightExtras, SceneError> {
    let Some(mut foley) = Foley::parse(extras, source, element)? else {
        return Ok(LightExtras::default());
    };
    let attenuation = foley
        .non_negative_triple("attenuation")?
        .map(|[c1, c2, c3]| Attenuation::Chapter { c1, c2, c3 });
    let shadows = foley.boolean("shadows")?;
    let warn = match foley.object("warn")? {
        None => None,
        Some(mut warn) => {
            let p = warn.non_negative("p")?;
            let cone_deg = warn.number("cone_deg")?;
            if let Some(cone) = cone_deg
                && !(cone > 0.0 && cone <= 180.0)
            {
                return Err(warn.invalid("cone_deg", format!("must be in (0, 180], got {cone}")));
            }
            let flaps = match warn.object("flaps")? {
                None => Flaps::default(),
                Some(mut flaps) => {
                    let parsed = Flaps {
                        x: flaps.slab("x")?,
                        y: flaps.slab("y")?,
                        z: flaps.slab("z")?,
                    };
                    flaps.warn_unknown(warnings);
                    parsed
                }
            };
            warn.warn_unknown(warnings);
            Some(WarnExtras { p, cone_deg, flaps })
        }
    };
    foley.warn_unknown(warnings);
    Ok(LightExtras {
        attenuation,
        shadows,
        warn,
    })
}

/// Reads a scene's `extras.foley` (`element` names the scene, `scenes[0] "cornell_box"`).
pub fn parse_scene_extras(
    extras: Option<&str>,
    source: &Path,
    element: &str,
    warnings: &mut Vec<String>,
) -> Result<SceneExtras, SceneError> {
    let Some(mut foley) = Foley::parse(extras, source, element)? else {
        return Ok(SceneExtras::default());
    };
    let ambient = foley.color("ambient")?;
    let depth_cue = match foley.object("depth_cue")? {
        None => None,
        Some(mut cue) => {
            let zf = cue.required("zf", Foley::number)?;
            let zb = cue.required("zb", Foley::number)?;
            if zf <= 0.0 {
                return Err(cue.invalid("zf", format!("must be > 0, got {zf}")));
            }
            if zb <= zf {
                return Err(cue.invalid("zb", format!("must be > zf = {zf}, got {zb}")));
            }
            let sf = cue.unit_interval("sf")?.unwrap_or(1.0);
            let sb = cue.unit_interval("sb")?.unwrap_or(0.0);
            let color = cue.color("color")?.unwrap_or(Vec3::ZERO);
            cue.warn_unknown(warnings);
            Some(DepthCue {
                zf,
                zb,
                sf,
                sb,
                color,
            })
        }
    };
    let overflow = foley.choice(
        "overflow",
        &[
            ("clamp", OverflowMode::Clamp),
            ("scale", OverflowMode::Scale),
            ("tonemap", OverflowMode::Tonemap),
        ],
    )?;
    let exposure = foley.number("exposure")?;
    foley.warn_unknown(warnings);
    Ok(SceneExtras {
        ambient,
        depth_cue,
        overflow,
        exposure,
    })
}

/// `nodes[i].extras.foley`: each field is `None` when the key is absent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NodeExtras {
    /// `detail_of`: the name of the node whose coplanar polygons this node's mesh polygons
    /// are detail polygons of (FvDFH 16.3.1); the importer resolves and checks it.
    pub detail_of: Option<String>,
    /// `bezier: {control_points: [[x, y, z], ...], patches: [[16 indices], ...]}`: bicubic
    /// Bezier patches in the node's frame (each patch row-major, P_ij at `4 i + j`; front on
    /// the side of P_u x P_v), drawn with the material `material` (an index into the file's
    /// materials, default glTF's default material).
    pub bezier: Option<(BezierSurface, Option<usize>)>,
}

/// Reads a node's `extras.foley` (`element` names the node, `nodes[2] "door"`).
///
/// # Errors
/// A non-string or empty `detail_of`, a malformed `bezier`, or malformed JSON.
pub fn parse_node_extras(
    extras: Option<&str>,
    source: &Path,
    element: &str,
    warnings: &mut Vec<String>,
) -> Result<NodeExtras, SceneError> {
    let Some(mut foley) = Foley::parse(extras, source, element)? else {
        return Ok(NodeExtras::default());
    };
    let detail_of = match foley.map.remove("detail_of") {
        None => None,
        Some(Value::String(name)) if !name.is_empty() => Some(name),
        Some(other) => return Err(foley.wrong_type("detail_of", "a node name", &other)),
    };
    let bezier = match foley.object("bezier")? {
        None => None,
        Some(mut bezier) => {
            let points = bezier.required("control_points", Foley::points)?;
            let patches = bezier.required("patches", Foley::patches)?;
            let material = bezier.index("material")?;
            let surface =
                BezierSurface::new(points, patches).map_err(|m| bezier.invalid("patches", m))?;
            bezier.warn_unknown(warnings);
            Some((surface, material))
        }
    };
    foley.warn_unknown(warnings);
    Ok(NodeExtras { detail_of, bezier })
}

/// One JSON object of foley parameters being read: keys are removed as they are read, so what is
/// left at the end is unknown.
struct Foley<'a> {
    map: Map<String, Value>,
    /// `materials[3] "glass" extras.foley` (or a nested object's path).
    element: String,
    source: &'a Path,
}

impl<'a> Foley<'a> {
    /// Parses raw `extras` JSON and takes its `foley` object; `None` if there is none.
    fn parse(
        extras: Option<&str>,
        source: &'a Path,
        element: &str,
    ) -> Result<Option<Self>, SceneError> {
        let Some(raw) = extras else {
            return Ok(None);
        };
        let value: Value = serde_json::from_str(raw).map_err(|e| SceneError::Malformed {
            path: source.to_owned(),
            message: format!("{element} extras: {e}"),
        })?;
        let Value::Object(mut extras) = value else {
            // glTF allows any JSON as extras; only an object can hold "foley".
            return Ok(None);
        };
        let path = format!("{element} extras.{KEY}");
        match extras.remove(KEY) {
            None => Ok(None),
            Some(Value::Object(map)) => Ok(Some(Self {
                map,
                element: path,
                source,
            })),
            Some(other) => Err(SceneError::Invalid {
                path: source.to_owned(),
                element: path,
                message: format!("must be an object, got {}", show(&other)),
            }),
        }
    }

    fn invalid(&self, key: &str, message: String) -> SceneError {
        SceneError::Invalid {
            path: self.source.to_owned(),
            element: format!("{}.{key}", self.element),
            message,
        }
    }

    fn wrong_type(&self, key: &str, expected: &str, got: &Value) -> SceneError {
        self.invalid(key, format!("must be {expected}, got {}", show(got)))
    }

    fn required<T>(
        &mut self,
        key: &str,
        read: fn(&mut Self, &str) -> Result<Option<T>, SceneError>,
    ) -> Result<T, SceneError> {
        read(self, key)?.ok_or_else(|| self.invalid(key, "is required".to_owned()))
    }

    /// A finite number.
    fn number(&mut self, key: &str) -> Result<Option<f32>, SceneError> {
        let Some(value) = self.map.remove(key) else {
            return Ok(None);
        };
        self.finite(key, &value).map(Some)
    }

    fn finite(&self, key: &str, value: &Value) -> Result<f32, SceneError> {
        let Some(x) = value.as_f64() else {
            return Err(self.wrong_type(key, "a number", value));
        };
        let x32 = x as f32;
        if !x32.is_finite() {
            return Err(self.invalid(key, format!("must be a finite 32-bit number, got {x}")));
        }
        Ok(x32)
    }

    fn non_negative(&mut self, key: &str) -> Result<Option<f32>, SceneError> {
        match self.number(key)? {
            Some(x) if x < 0.0 => Err(self.invalid(key, format!("must be >= 0, got {x}"))),
            x => Ok(x),
        }
    }

    fn positive(&mut self, key: &str) -> Result<Option<f32>, SceneError> {
        match self.number(key)? {
            Some(x) if x <= 0.0 => Err(self.invalid(key, format!("must be > 0, got {x}"))),
            x => Ok(x),
        }
    }

    fn unit_interval(&mut self, key: &str) -> Result<Option<f32>, SceneError> {
        match self.number(key)? {
            Some(x) if !(0.0..=1.0).contains(&x) => {
                Err(self.invalid(key, format!("must be in [0, 1], got {x}")))
            }
            x => Ok(x),
        }
    }

    /// An array of exactly `N` finite numbers.
    fn numbers<const N: usize>(&mut self, key: &str) -> Result<Option<[f32; N]>, SceneError> {
        let Some(value) = self.map.remove(key) else {
            return Ok(None);
        };
        let expected = format!("an array of {N} numbers");
        let Some(items) = value.as_array().filter(|a| a.len() == N) else {
            return Err(self.wrong_type(key, &expected, &value));
        };
        let mut out = [0.0; N];
        for (o, item) in out.iter_mut().zip(items) {
            if !item.is_number() {
                return Err(self.wrong_type(key, &expected, &value));
            }
            *o = self.finite(key, item)?;
        }
        Ok(Some(out))
    }

    fn non_negative_triple(&mut self, key: &str) -> Result<Option<[f32; 3]>, SceneError> {
        let triple = self.numbers::<3>(key)?;
        if let Some(t) = triple
            && t.iter().any(|&c| c < 0.0)
        {
            return Err(self.invalid(
                key,
                format!(
                    "every entry must be >= 0, got [{}, {}, {}]",
                    t[0], t[1], t[2]
                ),
            ));
        }
        Ok(triple)
    }

    /// A linear RGB colour: three finite numbers >= 0.
    fn color(&mut self, key: &str) -> Result<Option<Vec3>, SceneError> {
        Ok(self.non_negative_triple(key)?.map(Vec3::from_array))
    }

    /// Two linear RGB colours, `[[r, g, b], [r, g, b]]`.
    fn color_pair(&mut self, key: &str) -> Result<Option<[Vec3; 2]>, SceneError> {
        let Some(value) = self.map.remove(key) else {
            return Ok(None);
        };
        let Some(items) = value.as_array().filter(|a| a.len() == 2) else {
            return Err(self.wrong_type(key, "two colours [[r, g, b], [r, g, b]]", &value));
        };
        let mut out = [Vec3::ZERO; 2];
        for (i, item) in items.iter().enumerate() {
            let name = format!("{key}[{i}]");
            let mut one = Foley {
                map: Map::from_iter([(name.clone(), item.clone())]),
                element: self.element.clone(),
                source: self.source,
            };
            out[i] = one.color(&name)?.unwrap_or_default();
        }
        Ok(Some(out))
    }

    /// A flap slab `[min, max]` with `min <= max`.
    fn slab(&mut self, key: &str) -> Result<Option<[f32; 2]>, SceneError> {
        let slab = self.numbers::<2>(key)?;
        if let Some([min, max]) = slab
            && min > max
        {
            return Err(self.invalid(
                key,
                format!("must be [min, max] with min <= max, got [{min}, {max}]"),
            ));
        }
        Ok(slab)
    }

    /// A non-empty array of points `[x, y, z]`, each finite.
    fn points(&mut self, key: &str) -> Result<Option<Vec<Vec3>>, SceneError> {
        let Some(value) = self.map.remove(key) else {
            return Ok(None);
        };
        let Some(items) = value.as_array().filter(|a| !a.is_empty()) else {
            return Err(self.wrong_type(key, "a non-empty array of [x, y, z]", &value));
        };
        let mut out = Vec::with_capacity(items.len());
        for (k, item) in items.iter().enumerate() {
            let name = format!("{key}[{k}]");
            let mut one = Foley {
                map: Map::from_iter([(name.clone(), item.clone())]),
                element: self.element.clone(),
                source: self.source,
            };
            out.push(Vec3::from_array(
                one.numbers::<3>(&name)?.unwrap_or_default(),
            ));
        }
        Ok(Some(out))
    }

    /// A non-empty array of patches, each 16 integers >= 0 (range checked by the caller).
    fn patches(&mut self, key: &str) -> Result<Option<Vec<[u32; 16]>>, SceneError> {
        let Some(value) = self.map.remove(key) else {
            return Ok(None);
        };
        let Some(items) = value.as_array().filter(|a| !a.is_empty()) else {
            return Err(self.wrong_type(key, "a non-empty array of patches", &value));
        };
        let mut out = Vec::with_capacity(items.len());
        for (k, item) in items.iter().enumerate() {
            let expected = "an array of 16 control point indices (integers >= 0)";
            let indices: Option<Vec<u32>> =
                item.as_array().filter(|a| a.len() == 16).and_then(|a| {
                    a.iter()
                        .map(|i| i.as_u64().and_then(|i| u32::try_from(i).ok()))
                        .collect()
                });
            match indices.and_then(|i| <[u32; 16]>::try_from(i).ok()) {
                Some(patch) => out.push(patch),
                None => return Err(self.wrong_type(&format!("{key}[{k}]"), expected, item)),
            }
        }
        Ok(Some(out))
    }

    /// A non-negative integer (an index).
    fn index(&mut self, key: &str) -> Result<Option<usize>, SceneError> {
        match self.map.remove(key) {
            None => Ok(None),
            Some(value) => value
                .as_u64()
                .and_then(|i| usize::try_from(i).ok())
                .map(Some)
                .ok_or_else(|| self.wrong_type(key, "an integer >= 0", &value)),
        }
    }

    fn boolean(&mut self, key: &str) -> Result<Option<bool>, SceneError> {
        match self.map.remove(key) {
            None => Ok(None),
            Some(Value::Bool(b)) => Ok(Some(b)),
            Some(other) => Err(self.wrong_type(key, "true or false", &other)),
        }
    }

    /// One of the named strings.
    fn choice<T: Copy>(
        &mut self,
        key: &str,
        options: &[(&str, T)],
    ) -> Result<Option<T>, SceneError> {
        let Some(value) = self.map.remove(key) else {
            return Ok(None);
        };
        let names: Vec<String> = options
            .iter()
            .map(|(name, _)| format!("{name:?}"))
            .collect();
        let expected = format!("one of {}", names.join(", "));
        value
            .as_str()
            .and_then(|s| options.iter().find(|(name, _)| *name == s))
            .map(|&(_, t)| Some(t))
            .ok_or_else(|| self.wrong_type(key, &expected, &value))
    }

    /// A height map's `{texture, scale, texCoord}` (`bump` and `displacement`).
    fn height_map(&mut self) -> Result<BumpExtras, SceneError> {
        let texture = self.required("texture", Foley::index)?;
        let tex_coord = self.index("texCoord")?.unwrap_or(0);
        if tex_coord > 1 {
            return Err(self.invalid(
                "texCoord",
                format!("TEXCOORD_{tex_coord} is not supported (0 and 1 are)"),
            ));
        }
        Ok(BumpExtras {
            texture,
            scale: self.number("scale")?.unwrap_or(1.0),
            tex_coord: tex_coord as u32,
        })
    }

    /// A nested object, read with the same rules.
    fn object(&mut self, key: &str) -> Result<Option<Foley<'a>>, SceneError> {
        match self.map.remove(key) {
            None => Ok(None),
            Some(Value::Object(map)) => Ok(Some(Foley {
                map,
                element: format!("{}.{key}", self.element),
                source: self.source,
            })),
            Some(other) => Err(self.wrong_type(key, "an object", &other)),
        }
    }

    /// Every key not read is unknown: one warning each.
    fn warn_unknown(self, warnings: &mut Vec<String>) {
        for key in self.map.keys() {
            let message = format!("{}: unknown key {key:?} ignored", self.element);
            if !warnings.contains(&message) {
                warnings.push(message);
            }
        }
    }
}

/// A JSON value for a message, cut short if long.
fn show(value: &Value) -> String {
    const MAX: usize = 60;
    let text = value.to_string();
    if text.chars().count() <= MAX {
        text
    } else {
        let cut: String = text.chars().take(MAX).collect();
        format!("{cut}...")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn material(json: &str) -> Result<MaterialExtras, SceneError> {
        parse_material_extras(
            Some(json),
            Path::new("t.gltf"),
            "materials[3] \"glass\"",
            &mut Vec::new(),
        )
    }

    #[test]
    fn absent_or_foreign_extras_are_empty() {
        assert_eq!(material("{}").unwrap(), MaterialExtras::default());
        assert_eq!(material("[1, 2]").unwrap(), MaterialExtras::default());
        assert_eq!(
            material(r#"{"other": 1}"#).unwrap(),
            MaterialExtras::default()
        );
        let none = parse_material_extras(None, Path::new("t"), "m", &mut Vec::new()).unwrap();
        assert_eq!(none, MaterialExtras::default());
    }

    #[test]
    fn material_keys_are_read() {
        let m = material(
            r#"{"foley": {"od": [0.5, 0.25, 0], "kd": 0.3, "ka": 0.2, "ks": 0.7, "n": 50,
                "os": [1, 0.5, 0.5], "specular": "halfway", "kr": 0.1, "kt": 0.4,
                "ot": [0.9, 0.9, 1], "eta": 1.33, "transparency": "screen-door"}}"#,
        )
        .unwrap();
        assert_eq!(m.od, Some(Vec3::new(0.5, 0.25, 0.0)));
        assert_eq!(m.kd, Some(0.3));
        assert_eq!(m.ka, Some(0.2));
        assert_eq!(m.ks, Some(0.7));
        assert_eq!(m.n, Some(50.0));
        assert_eq!(m.os, Some(Vec3::new(1.0, 0.5, 0.5)));
        assert_eq!(m.specular, Some(SpecularModel::Halfway));
        assert_eq!(m.kr, Some(0.1));
        assert_eq!(m.kt, Some(0.4));
        assert_eq!(m.ot, Some(Vec3::new(0.9, 0.9, 1.0)));
        assert_eq!(m.eta, Some(1.33));
        assert_eq!(m.transparency, Some(TransparencyMode::ScreenDoor));
    }

    #[test]
    fn invalid_values_name_element_key_and_value() {
        let e = material(r#"{"foley": {"eta": -1}}"#)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.gltf: materials[3] \"glass\" extras.foley.eta: must be > 0, got -1"
        );
        let e = material(r#"{"foley": {"kd": "0.5"}}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("extras.foley.kd") && e.contains("\"0.5\""),
            "{e}"
        );
        let e = material(r#"{"foley": {"od": [1, 2]}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("extras.foley.od") && e.contains("[1,2]"), "{e}");
        let e = material(r#"{"foley": {"os": [1, -2, 0]}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("extras.foley.os") && e.contains(">= 0"), "{e}");
        let e = material(r#"{"foley": {"specular": "blinn"}}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("extras.foley.specular") && e.contains("\"blinn\""),
            "{e}"
        );
        let e = material(r#"{"foley": {"n": 1e300}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("extras.foley.n") && e.contains("finite"), "{e}");
        let e = material(r#"{"foley": 3}"#).unwrap_err().to_string();
        assert!(e.contains("extras.foley") && e.contains("object"), "{e}");
    }

    #[test]
    fn unknown_keys_warn_once() {
        let mut warnings = Vec::new();
        for _ in 0..2 {
            parse_material_extras(
                Some(r#"{"foley": {"kd": 0.5, "shininess": 3}}"#),
                Path::new("t"),
                "materials[0] \"a\"",
                &mut warnings,
            )
            .unwrap();
        }
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("shininess") && warnings[0].contains("materials[0]"));
    }

    #[test]
    fn light_keys_are_read() {
        let mut warnings = Vec::new();
        let l = parse_light_extras(
            Some(
                r#"{"foley": {"attenuation": [1, 0.5, 0.25], "shadows": false,
                   "warn": {"p": 8, "cone_deg": 30, "flaps": {"x": [-1, 1], "z": [0, 5], "q": 1}}}}"#,
            ),
            Path::new("t"),
            "lights[0]",
            &mut warnings,
        )
        .unwrap();
        assert_eq!(
            l.attenuation,
            Some(Attenuation::Chapter {
                c1: 1.0,
                c2: 0.5,
                c3: 0.25
            })
        );
        assert_eq!(l.shadows, Some(false));
        let warn = l.warn.unwrap();
        assert_eq!(warn.p, Some(8.0));
        assert_eq!(warn.cone_deg, Some(30.0));
        assert_eq!(warn.flaps.x, Some([-1.0, 1.0]));
        assert_eq!(warn.flaps.y, None);
        assert_eq!(warn.flaps.z, Some([0.0, 5.0]));
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("extras.foley.warn.flaps") && warnings[0].contains("\"q\""));
    }

    #[test]
    fn bad_light_values_are_errors() {
        let parse = |json: &str| {
            parse_light_extras(Some(json), Path::new("t"), "lights[0]", &mut Vec::new())
                .unwrap_err()
                .to_string()
        };
        assert!(parse(r#"{"foley": {"shadows": 1}}"#).contains("extras.foley.shadows"));
        assert!(parse(r#"{"foley": {"attenuation": [1, -1, 0]}}"#).contains("attenuation"));
        assert!(parse(r#"{"foley": {"warn": {"cone_deg": 0}}}"#).contains("warn.cone_deg"));
        assert!(parse(r#"{"foley": {"warn": {"flaps": {"y": [2, 1]}}}}"#).contains("flaps.y"));
        assert!(parse(r#"{"foley": {"warn": 1}}"#).contains("extras.foley.warn"));
    }

    #[test]
    fn scene_keys_are_read_and_checked() {
        let parse = |json: &str| {
            parse_scene_extras(Some(json), Path::new("t"), "scenes[0]", &mut Vec::new())
        };
        let s = parse(
            r#"{"foley": {"ambient": [0.1, 0.2, 0.3], "overflow": "tonemap", "exposure": -1.5,
               "depth_cue": {"zf": 1, "zb": 10, "sf": 0.9, "sb": 0.1, "color": [0.5, 0.5, 0.5]}}}"#,
        )
        .unwrap();
        assert_eq!(s.ambient, Some(Vec3::new(0.1, 0.2, 0.3)));
        assert_eq!(s.overflow, Some(OverflowMode::Tonemap));
        assert_eq!(s.exposure, Some(-1.5));
        assert_eq!(
            s.depth_cue,
            Some(DepthCue {
                zf: 1.0,
                zb: 10.0,
                sf: 0.9,
                sb: 0.1,
                color: Vec3::splat(0.5)
            })
        );
        let cue = parse(r#"{"foley": {"depth_cue": {"zf": 2, "zb": 3}}}"#)
            .unwrap()
            .depth_cue
            .unwrap();
        assert_eq!((cue.sf, cue.sb, cue.color), (1.0, 0.0, Vec3::ZERO));
        let e = parse(r#"{"foley": {"depth_cue": {"zf": 2, "zb": 1}}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth_cue.zb"), "{e}");
        let e = parse(r#"{"foley": {"depth_cue": {"zb": 1}}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth_cue.zf") && e.contains("required"), "{e}");
        let e = parse(r#"{"foley": {"depth_cue": {"zf": 1, "zb": 2, "sb": 2}}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("depth_cue.sb"), "{e}");
        let e = parse(r#"{"foley": {"overflow": "clip"}}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("extras.foley.overflow") && e.contains("\"clip\""),
            "{e}"
        );
    }
}
