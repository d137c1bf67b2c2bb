//! Per-frame times summarised as a frame loop reports them: median and 95th percentile.

/// Frame times, seconds, in the order they were recorded.
#[derive(Clone, Debug, Default)]
pub struct FrameTimes(pub Vec<f64>);

impl FrameTimes {
    /// Records one frame.
    pub fn push(&mut self, seconds: f64) {
        self.0.push(seconds);
    }

    /// The `q`-quantile (q in [0, 1]) by the nearest-rank method: the smallest time that at
    /// least `q` of the frames do not exceed. `None` without frames.
    #[must_use]
    pub fn quantile(&self, q: f64) -> Option<f64> {
        let mut sorted = self.0.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        // Nearest rank: ceil(q n), at least 1.
        let rank = ((q.clamp(0.0, 1.0) * n as f64).ceil() as usize).max(1);
        sorted.get(rank.min(n).checked_sub(1)?).copied()
    }

    /// The median (nearest rank).
    #[must_use]
    pub fn median(&self) -> Option<f64> {
        self.quantile(0.5)
    }

    /// The 95th percentile (nearest rank).
    #[must_use]
    pub fn p95(&self) -> Option<f64> {
        self.quantile(0.95)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles_of_one_to_a_hundred() {
        // 1..=100 shuffled: the q-quantile by nearest rank is ceil(100 q).
        let times = FrameTimes((1..=100).map(|i| f64::from((i * 37) % 100 + 1)).collect());
        assert_eq!(times.median(), Some(50.0));
        assert_eq!(times.p95(), Some(95.0));
        assert_eq!(times.quantile(0.0), Some(1.0));
        assert_eq!(times.quantile(1.0), Some(100.0));
        assert_eq!(FrameTimes::default().median(), None);
    }
}
