//! `--shard i/n` and `foley bench merge`: a suite split over the jobs of an existing
//! scheduler (a CI matrix, a Slurm job array) and joined again. Case k of the suite (0-based,
//! file order) belongs to shard `k mod n + 1`, which depends on the suite file alone, so every
//! job picks its cases without talking to the others; the merge puts the cases back in suite
//! order, so the merged `bench.json` is the unsharded one's (apart from the timings).

use std::collections::BTreeSet;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::BenchReport;

/// Shard `index` of `count` (1-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1..=count.
    pub index: usize,
    /// Shards in all, at least 1.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` (clap's value parser for `--shard`).
    ///
    /// # Errors
    /// Not two integers with `1 <= I <= N`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = || format!("expected I/N with 1 <= I <= N (e.g. 2/4), found {text:?}");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if !(1..=count).contains(&index) {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// Whether the suite's case `case_index` (0-based) is this shard's.
    #[must_use]
    pub fn holds(self, case_index: usize) -> bool {
        case_index % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Joins the shards' reports (each with the file it came from, for messages) into the
/// suite's report: all of one suite, counter, tolerance and shard count, each shard once.
///
/// # Errors
/// A report that is not a shard, or does not fit the others, named by its file; a shard
/// missing or given twice.
pub fn merge(reports: Vec<(PathBuf, BenchReport)>) -> Result<BenchReport, String> {
    let Some((first_path, first)) = reports.first() else {
        return Err("bench merge: no shard given".to_owned());
    };
    let Some(first_shard) = first.shard else {
        return Err(format!(
            "{}: not a shard's bench.json (it has no shard; run with --shard I/N)",
            first_path.display()
        ));
    };
    let mut seen = BTreeSet::new();
    let mut names = BTreeSet::new();
    let mut cases = Vec::new();
    for (path, report) in &reports {
        let at = path.display();
        let shard = report.shard.ok_or_else(|| {
            format!("{at}: not a shard's bench.json (it has no shard; run with --shard I/N)")
        })?;
        let differs = |what: &str, a: &dyn std::fmt::Debug, b: &dyn std::fmt::Debug| {
            format!(
                "{at}: {what} {b:?} differs from {:?} in {}",
                a,
                first_path.display()
            )
        };
        if report.suite != first.suite {
            return Err(differs("suite", &first.suite, &report.suite));
        }
        if shard.count != first_shard.count {
            return Err(differs("shard count", &first_shard.count, &shard.count));
        }
        if report.counter != first.counter {
            return Err(differs("counter", &first.counter, &report.counter));
        }
        if report.tolerance != first.tolerance {
            return Err(differs("tolerance", &first.tolerance, &report.tolerance));
        }
        if report.suite_cases != first.suite_cases {
            return Err(differs(
                "suite_cases",
                &first.suite_cases,
                &report.suite_cases,
            ));
        }
        if !seen.insert(shard.index) {
            return Err(format!("{at}: shard {shard} is given twice"));
        }
        for case in &report.cases {
            if !names.insert(case.name.clone()) {
                return Err(format!("{at}: case {:?} is in two shards", case.name));
            }
            cases.push(case.clone());
        }
    }
    if let Some(missing) = (1..=first_shard.count).find(|i| !seen.contains(i)) {
        return Err(format!(
            "bench merge: shard {missing}/{} is missing",
            first_shard.count
        ));
    }
    if cases.len() != first.suite_cases {
        return Err(format!(
            "bench merge: the shards hold {} cases, the suite {}",
            cases.len(),
            first.suite_cases
        ));
    }
    cases.sort_by_key(|c| c.index);
    Ok(BenchReport {
        regressions: cases
            .iter()
            .filter(|c| c.regression)
            .map(|c| c.name.clone())
            .collect(),
        cases,
        shard: None,
        ..first.clone()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_cases() {
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/3", "4/3", "1", "a/b", "1/0"] {
            assert!(Shard::parse(bad).unwrap_err().contains(bad), "{bad}");
        }
        let n = 3;
        for k in 0..10 {
            let owners = (1..=n)
                .filter(|&i| Shard { index: i, count: n }.holds(k))
                .count();
            assert_eq!(owners, 1, "case {k}");
        }
    }
}
