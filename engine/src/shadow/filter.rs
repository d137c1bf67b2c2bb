//! How a shadow map's depth test reads its texels: percentage-closer filtering (Reeves,
//! Salesin and Cook 1987) over the 2x2 texels around the point, or the one texel holding it.

/// How the depth test's taps are read and weighted (percentage-closer filtering, Reeves,
/// Salesin and Cook 1987).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ShadowFilter {
    /// The 2x2 texels around the point, weighted bilinearly (4 taps): the hard lights'
    /// filter, so one shadow edge is not a staircase of texels.
    #[default]
    Bilinear,
    /// The one texel holding the point (1 tap): an area sample's, whose hard edge is one of
    /// the 16 the penumbra averages (their offsets blur the texels' steps as a filter would).
    Nearest,
}

impl ShadowFilter {
    /// How far (texels, per axis) the taps lie from the point's texel coordinates.
    #[must_use]
    pub fn footprint(self) -> f32 {
        match self {
            Self::Bilinear => 1.0,
            Self::Nearest => 0.5,
        }
    }

    /// The `--set shadow_area_filter=` value.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Bilinear => "bilinear",
            Self::Nearest => "nearest",
        }
    }

    /// The filter named `s`, if known.
    #[must_use]
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "bilinear" => Some(Self::Bilinear),
            "nearest" => Some(Self::Nearest),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each filter reads back from its `--set` name; an unknown name is none; the one tap
    /// reaches half as far as the four.
    #[test]
    fn names_round_trip_and_footprints_halve() {
        for f in [ShadowFilter::Bilinear, ShadowFilter::Nearest] {
            assert_eq!(ShadowFilter::from_name(f.name()), Some(f));
        }
        assert_eq!(ShadowFilter::from_name("trilinear"), None);
        assert_eq!(
            ShadowFilter::Nearest.footprint(),
            0.5 * ShadowFilter::Bilinear.footprint()
        );
    }
}
