//! The rule that picks the first pass's default solver and refuses a mesh whose solver would
//! not fit the memory limit, applied twice: by [`super::configure`] on an estimate from the
//! surface area (before anything is meshed, so a scene far too fine is refused at once), and
//! by [`super::recipe::mesh_into_patches`] on the mesh's own counts. The estimate alone can be
//! far off: every polygon is at least one element, and a connected triangle mesh is cut to its
//! longest edge's count (the Khronos Duck, 3.5 m^2 of 4,212 triangles, is about 90 elements
//! by its area, at least 2,106 by its triangles, and meshed into 15,727 at the default size,
//! whose dense matrices take 1.8 GiB).

use foley_engine::memory::MemoryLimit;

use super::{RadiositySettings, SolverKind, shot_rows};

/// Most elements a scene may be meshed into (the solvers' work, not their memory, bounds it:
/// 10^5 elements solve in about a minute, progressive refinement's work grows as n^2).
pub const MAX_ELEMENTS: f64 = 250_000.0;

/// Most entries (elements x patches) of the dense matrix the default solver builds: above, the
/// default is hierarchical radiosity (at 4,000 elements of the Cornell box it is faster).
pub const DENSE_ENTRIES: f64 = 16e6;

/// Bytes per element hierarchical radiosity keeps besides the per-element state: its nodes
/// (about 1.5 per element, 96 bytes each, and three f64 colours each while solving) and its
/// links (12 bytes each, about 250 per element on the Cornell box at the default
/// `link_epsilon`: 3.2 KB per element measured at 1.6 x 10^5 elements).
pub const HIERARCHICAL_BYTES_PER_ELEMENT: f64 = 4096.0;

/// Bytes the first pass of `settings` needs for `elements` elements in `patches` patches: the
/// gathering solvers keep an element-by-patch matrix of f32 (and a patch-by-patch one when
/// elements are finer); progressive refinement one row per shot. Both keep about 1 KB of
/// per-element state (mesh, display vertices, radiosities, the world batch's share).
#[must_use]
pub fn memory_estimate(settings: &RadiositySettings, elements: f64, patches: f64) -> f64 {
    let state = 1024.0 * elements;
    if settings.dense() {
        4.0 * elements * patches + 4.0 * patches * patches + state
    } else if settings.solver == SolverKind::Hierarchical {
        state + HIERARCHICAL_BYTES_PER_ELEMENT * elements
    } else {
        // Two triangles and about one vertex per element.
        state
            + shot_rows::shot_bytes(
                elements,
                2.0 * elements,
                elements,
                settings.hemicube_resolution,
            )
    }
}

/// The default solver for `elements` in `patches` under `limit`: Gauss-Seidel while its dense
/// matrix fits the limit and has at most [`DENSE_ENTRIES`] entries, else hierarchical
/// radiosity, whose memory is linear in its links (measured faster from about 4,000 elements
/// on; README).
#[must_use]
pub fn default_solver(
    settings: &RadiositySettings,
    elements: f64,
    patches: f64,
    limit: &MemoryLimit,
) -> SolverKind {
    let dense = RadiositySettings {
        solver: SolverKind::GaussSeidel,
        progressive_images: None,
        ..settings.clone()
    };
    if elements * patches <= DENSE_ENTRIES
        && limit
            .check("", memory_estimate(&dense, elements, patches))
            .is_ok()
    {
        SolverKind::GaussSeidel
    } else {
        SolverKind::Hierarchical
    }
}

/// Applies the rule to `settings` for `elements` and `patches` (`what` names them in the
/// message): the default solver when none was asked for ([`RadiositySettings::solver_auto`]),
/// then the refusals, whose message ends with `hint`, what to change.
pub fn fit_solver(
    settings: &mut RadiositySettings,
    elements: f64,
    patches: f64,
    limit: &MemoryLimit,
    what: &str,
    hint: &str,
) -> Result<(), String> {
    if settings.solver_auto {
        settings.solver = default_solver(settings, elements, patches, limit);
    }
    if elements > MAX_ELEMENTS {
        return Err(format!(
            "{what}: more than the {MAX_ELEMENTS:.0} elements the solvers finish in minutes: \
             {hint}"
        ));
    }
    let solver = match settings.solver {
        SolverKind::Progressive => "progressive refinement",
        SolverKind::Hierarchical => "hierarchical links",
        SolverKind::Jacobi | SolverKind::GaussSeidel => "dense form factors",
    };
    limit
        .check(
            &format!("{what} ({solver})"),
            memory_estimate(settings, elements, patches),
        )
        .map_err(|message| format!("{message}: {hint}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GIB: u64 = 1 << 30;
    const HINT: &str = "use a larger size";

    #[test]
    fn the_default_is_dense_up_to_the_entry_cap_then_hierarchical() {
        let mut s = RadiositySettings {
            solver_auto: true,
            ..RadiositySettings::default()
        };
        let limit = MemoryLimit { bytes: 8 * GIB };
        fit_solver(&mut s, 4000.0, 4000.0, &limit, "x", HINT).expect("fits");
        assert_eq!(s.solver, SolverKind::GaussSeidel);
        fit_solver(&mut s, 15_727.0, 15_727.0, &limit, "x", HINT).expect("fits");
        assert_eq!(s.solver, SolverKind::Hierarchical);
        // Back to dense when the mesh becomes coarse again.
        fit_solver(&mut s, 1100.0, 1100.0, &limit, "x", HINT).expect("fits");
        assert_eq!(s.solver, SolverKind::GaussSeidel);
        // Under the entry cap (9 x 10^6) but not under the memory limit (8 n^2 = 72 MB).
        let small = MemoryLimit { bytes: 64 << 20 };
        fit_solver(&mut s, 3000.0, 3000.0, &small, "x", HINT).expect("the links fit");
        assert_eq!(s.solver, SolverKind::Hierarchical);
    }

    #[test]
    fn an_asked_for_solver_stays_and_is_refused_when_it_does_not_fit() {
        let mut s = RadiositySettings {
            solver: SolverKind::Jacobi,
            ..RadiositySettings::default()
        };
        let limit = MemoryLimit { bytes: 64 << 20 };
        fit_solver(&mut s, 1000.0, 1000.0, &limit, "x", HINT).expect("4 MB fit");
        let err = fit_solver(&mut s, 15_727.0, 15_727.0, &limit, "the mesh", HINT)
            .expect_err("2 GB do not fit 64 MB");
        assert_eq!(s.solver, SolverKind::Jacobi);
        assert!(
            err.starts_with("the mesh (dense form factors) needs about")
                && err.ends_with("use a larger size"),
            "{err}"
        );
        let err = fit_solver(&mut s, 3e5, 3e5, &limit, "the mesh", HINT).expect_err("cap");
        assert!(err.contains("250000 elements"), "{err}");
    }
}
