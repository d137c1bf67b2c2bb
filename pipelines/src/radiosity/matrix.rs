//! The form-factor matrix, dense rows of f32 (FvDFH 16.13.1), and the checks every row must pass:
//! `F_ii = 0` for a plane, row sums at most 1 (1 in a closed scene), and reciprocity
//! `A_i F_ij = A_j F_ji`.

use rayon::prelude::*;

use super::meshing::PatchMesh;

/// Form factors `F_ij`, row-major: row i is what receiver i sees of each source j.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FormFactorMatrix {
    /// Receivers (elements or patches).
    pub rows: usize,
    /// Sources (patches).
    pub cols: usize,
    /// `rows * cols` entries.
    pub data: Vec<f32>,
}

impl FormFactorMatrix {
    /// A matrix of zeros.
    #[must_use]
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// Row `i`.
    #[must_use]
    #[inline]
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// `F_ij`.
    #[must_use]
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.cols + j]
    }

    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.data.len() * 4
    }
}

/// Patch-to-patch form factors from element-to-patch ones (substructuring, Cohen et al. 1986):
/// `F_ij = sum_{e in i} (A_e / A_i) F_ej`.
#[must_use]
pub fn patch_form_factors(elements: &FormFactorMatrix, mesh: &PatchMesh) -> FormFactorMatrix {
    let np = mesh.patch_count();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); np];
    for (e, &p) in mesh.element_patch.iter().enumerate() {
        members[p as usize].push(e as u32);
    }
    let mut f = FormFactorMatrix::zeros(np, elements.cols);
    let cols = f.cols.max(1);
    f.data
        .par_chunks_mut(cols)
        .enumerate()
        .for_each(|(p, row)| {
            let area = mesh.patch_area[p];
            for &e in &members[p] {
                let w = mesh.element_area[e as usize] / area;
                for (r, &x) in row.iter_mut().zip(elements.row(e as usize)) {
                    *r += w * x;
                }
            }
        });
    f
}

/// What the row checks found (patch-to-patch matrix).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RowChecks {
    /// Largest `|F_ii|`.
    pub self_max: f64,
    /// Smallest row sum.
    pub row_sum_min: f64,
    /// Largest row sum.
    pub row_sum_max: f64,
    /// Area-weighted mean row sum.
    pub row_sum_mean: f64,
    /// Reciprocity error: `sum |A_i F_ij - A_j F_ji| / sum (A_i F_ij + A_j F_ji)` over i < j.
    pub reciprocity: f64,
    /// Entries that are NaN, infinite or negative.
    pub invalid: u64,
}

/// Checks a square patch-to-patch matrix with patch areas `area`.
#[must_use]
pub fn check_rows(f: &FormFactorMatrix, area: &[f32]) -> RowChecks {
    let n = f.rows.min(f.cols);
    if n == 0 {
        return RowChecks::default();
    }
    // Per row: F_ii, the row sum, invalid entries, and the reciprocity sums over j > i.
    let rows: Vec<(f64, f64, u64, f64, f64)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let row = f.row(i);
            let sum: f64 = row.iter().map(|&x| f64::from(x)).sum();
            let invalid = row.iter().filter(|x| !x.is_finite() || **x < 0.0).count() as u64;
            let (mut diff, mut total) = (0.0, 0.0);
            let ai = f64::from(area[i]);
            for j in i + 1..n {
                let a = ai * f64::from(row[j]);
                let b = f64::from(area[j]) * f64::from(f.get(j, i));
                diff += (a - b).abs();
                total += a + b;
            }
            (f64::from(row[i]).abs(), sum, invalid, diff, total)
        })
        .collect();
    let total_area: f64 = area.iter().map(|&a| f64::from(a)).sum();
    let mut c = RowChecks {
        row_sum_min: f64::INFINITY,
        row_sum_max: f64::NEG_INFINITY,
        ..RowChecks::default()
    };
    let (mut diff, mut total) = (0.0, 0.0);
    for (i, (s, sum, invalid, d, t)) in rows.into_iter().enumerate() {
        c.self_max = c.self_max.max(s);
        c.row_sum_min = c.row_sum_min.min(sum);
        c.row_sum_max = c.row_sum_max.max(sum);
        c.row_sum_mean += sum * f64::from(area[i]) / total_area.max(f64::MIN_POSITIVE);
        c.invalid += invalid;
        diff += d;
        total += t;
    }
    c.reciprocity = if total > 0.0 { diff / total } else { 0.0 };
    c
}
