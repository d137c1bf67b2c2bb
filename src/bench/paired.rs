//! `--baseline-bin`: this binary against an earlier one, run in alternation (baseline, this,
//! baseline, this, ...) so the machine's load in each moment hits both. The figure is the
//! ratio of the medians; its 95 % interval is a paired bootstrap (Efron 1979): the repeat
//! pairs are resampled with replacement, keeping each pair together, so the noise the two
//! runs of a pair share cancels. A regression is called only when the whole interval lies
//! above `1 + tolerance`, an improvement only when it lies below `1 / (1 + tolerance)`.

use serde::{Deserialize, Serialize};

/// Bootstrap resamples.
const RESAMPLES: usize = 2000;

/// What the interval says.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Slower than the baseline beyond the tolerance, beyond the noise.
    Regression,
    /// Faster beyond the tolerance, beyond the noise.
    Improvement,
    /// Within the tolerance, or not told apart from the noise.
    Unchanged,
}

/// One case against the baseline binary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedComparison {
    /// `seconds` or `instructions`.
    pub measure: String,
    /// Median of this binary's repeats.
    pub median: f64,
    /// Median of the baseline binary's repeats.
    pub baseline_median: f64,
    /// `median / baseline_median`.
    pub ratio: f64,
    /// 2.5 % point of the bootstrap ratios.
    pub ratio_low: f64,
    /// 97.5 % point of the bootstrap ratios.
    pub ratio_high: f64,
    /// What the interval says against the tolerance.
    pub verdict: Verdict,
}

/// The median of `values` (sorted in place).
pub(crate) fn median_of(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// SplitMix64 (Steele, Lea and Flood 2014): a fixed seed, so a verdict is reproducible.
fn split_mix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Compares paired repeats: `current[k]` ran right after `baseline[k]`. Both non-empty and
/// of one length, values positive.
#[must_use]
pub fn compare(
    measure: &str,
    current: &[f64],
    baseline: &[f64],
    tolerance: f64,
) -> PairedComparison {
    debug_assert!(!current.is_empty() && current.len() == baseline.len());
    let ratio_of =
        |c: &mut [f64], b: &mut [f64]| median_of(c) / median_of(b).max(f64::MIN_POSITIVE);
    let median = median_of(&mut current.to_vec());
    let baseline_median = median_of(&mut baseline.to_vec());
    let ratio = ratio_of(&mut current.to_vec(), &mut baseline.to_vec());
    // Resample whole pairs.
    let n = current.len();
    let mut state = 0x0066_6f6c_6579_u64; // "foley"
    let (mut c, mut b) = (vec![0.0; n], vec![0.0; n]);
    let mut ratios: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            for k in 0..n {
                let pick = (split_mix(&mut state) % n as u64) as usize;
                c[k] = current[pick];
                b[k] = baseline[pick];
            }
            ratio_of(&mut c, &mut b)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let at = |q: f64| ratios[((q * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
    let (ratio_low, ratio_high) = (at(0.025), at(0.975));
    let verdict = if ratio_low > 1.0 + tolerance {
        Verdict::Regression
    } else if ratio_high < 1.0 / (1.0 + tolerance) {
        Verdict::Improvement
    } else {
        Verdict::Unchanged
    };
    PairedComparison {
        measure: measure.to_owned(),
        median,
        baseline_median,
        ratio,
        ratio_low,
        ratio_high,
        verdict,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shared_slowdown_cancels_and_a_real_one_is_called() {
        // The machine's load swings 3x between pairs; each pair's two runs see the same.
        let load = [1.0, 3.0, 1.5, 2.5, 1.2, 2.8, 1.1];
        let baseline: Vec<f64> = load.iter().map(|l| 0.1 * l).collect();
        let same: Vec<f64> = load.iter().map(|l| 0.1 * l * 1.01).collect();
        let slower: Vec<f64> = load.iter().map(|l| 0.1 * l * 1.5).collect();
        let c = compare("seconds", &same, &baseline, 0.1);
        assert!((c.ratio - 1.01).abs() < 1e-9, "{c:?}");
        assert!(c.ratio_low <= c.ratio && c.ratio <= c.ratio_high);
        assert_eq!(c.verdict, Verdict::Unchanged);
        let c = compare("seconds", &slower, &baseline, 0.1);
        assert!(c.ratio_low > 1.1, "{c:?}");
        assert_eq!(c.verdict, Verdict::Regression);
        let c = compare("seconds", &baseline, &slower, 0.1);
        assert_eq!(c.verdict, Verdict::Improvement);
        // Noise of +-30 % around a 1.2x slowdown: the interval straddles 1.1, no verdict.
        let noisy: Vec<f64> = [0.84, 1.56, 0.9, 1.5, 1.2, 0.85, 1.55]
            .iter()
            .zip(&baseline)
            .map(|(r, b)| r * b)
            .collect();
        let c = compare("seconds", &noisy, &baseline, 0.1);
        assert!(c.ratio_low < 1.1 && c.ratio_high > 1.1, "{c:?}");
        assert_eq!(c.verdict, Verdict::Unchanged);
    }
}
