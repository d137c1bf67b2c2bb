//! Each pipeline's own quality knob, as a ladder of settings from cheap to converged: samples
//! per pixel for `raytrace`; area-light samples (with spp and, for the z-buffer pipelines, the
//! shadow map's size) for the local pipelines; patch size, hemicube resolution and iteration
//! count for `radiosity`, with the final pass on its upper rungs.

use std::collections::BTreeMap;

use foley_pipelines::PipelineName;

/// Rungs of every ladder.
pub const LEVELS: usize = 4;

/// One point of a sweep: samples per pixel and `--set` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct QualityLevel {
    /// Samples per pixel.
    pub spp: u32,
    /// Pipeline settings.
    pub settings: BTreeMap<String, String>,
}

impl QualityLevel {
    /// A short label for the sheet, the table and the report: `spp 4 area_samples 16 ...`.
    #[must_use]
    pub fn label(&self) -> String {
        let mut s = format!("spp {}", self.spp);
        for (k, v) in &self.settings {
            s.push_str(&format!(" {} {v}", short(k)));
        }
        s
    }
}

/// The settings' names as the sheet's narrow labels print them.
fn short(key: &str) -> &str {
    match key {
        "area_samples" => "area",
        "shadow_map_size" => "map",
        "patch_size" => "patch",
        "hemicube_resolution" => "hemicube",
        "max_iterations" => "iter",
        "final_gather" => "gather",
        k => k,
    }
}

fn level(spp: u32, pairs: &[(&str, String)]) -> QualityLevel {
    QualityLevel {
        spp,
        settings: pairs
            .iter()
            .map(|(k, v)| ((*k).to_owned(), v.clone()))
            .collect(),
    }
}

/// Rung `k` (0 = cheapest, below [`LEVELS`]) of `pipeline`'s ladder.
#[must_use]
pub fn quality_level(pipeline: PipelineName, k: usize) -> QualityLevel {
    let k = k.min(LEVELS - 1);
    let spp = [1u32, 1, 4, 16][k];
    let area = [1u32, 4, 16, 64][k].to_string();
    match pipeline {
        PipelineName::RayTrace => level([1, 4, 16, 64][k], &[]),
        PipelineName::ZBufferFlat | PipelineName::ZBufferGouraud | PipelineName::ZBufferPhong => {
            let map = [256u32, 512, 1024, 2048][k].to_string();
            level(spp, &[("area_samples", area), ("shadow_map_size", map)])
        }
        // bsp-phong's shadows are the SVBSP tree's, exact: no map to size.
        PipelineName::BspPhong => level(spp, &[("area_samples", area)]),
        PipelineName::Radiosity => {
            let mut q = level(
                [1, 4, 4, 16][k],
                &[
                    ("patch_size", ["0.4", "0.2", "0.1", "0.07"][k].to_owned()),
                    ("hemicube_resolution", [32u32, 64, 128, 256][k].to_string()),
                    ("max_iterations", [4u32, 16, 64, 256][k].to_string()),
                ],
            );
            // The upper rungs add the final pass: direct light per pixel, which halves the
            // error outside the emitters at the same patch size.
            if k >= 2 {
                q.settings.insert("final_gather".into(), "on".into());
            }
            q
        }
    }
}
