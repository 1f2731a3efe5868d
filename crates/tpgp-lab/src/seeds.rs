//! Which seeds of the synthetic generators ([`crate::synth`], [`crate::approach`]) have been
//! used for what, so that reported numbers come from sets no choice has seen (issue 17).
//!
//! - **Dev** seeds decided designs and defaults: looked at, diagnosed, fixed on.
//! - **Check** seeds confirmed a choice made on dev seeds once; failures seen on them were
//!   diagnosed too, so they are no longer clean.
//! - **Report** seeds (100-119) are for `tpgp bench paper` only: nothing is chosen, tuned or
//!   diagnosed on them. A failure seen there is reported as it is; a fix for it is then
//!   developed and checked on new dev seeds, never on the report seed that showed it.
//!
//! Tests use dev seeds. The same list is written out in docs/results.md.

use std::ops::RangeInclusive;

/// Report seeds: `tpgp bench paper` for docs/results.md, and nothing else.
pub const REPORT: RangeInclusive<u64> = 100..=119;

/// Report seeds of the other benchmarks (`tpgp bench incremental` 123-125, `tpgp bench active`
/// 126-128; docs/incremental.md, docs/active.md):
/// clean in the same sense as [`REPORT`], kept apart so that neither benchmark spends the
/// other's.
/// 120-122 were looked at before the warm start's iterations were chosen, so they are dev.
pub const BENCH_REPORT: RangeInclusive<u64> = 123..=139;

/// What a seed has been used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeedRole {
    /// Decided designs (synth 0-7, 14-23 and 24-99 reserved for that; the approach
    /// generator's 1-9).
    Dev,
    /// Confirmed a dev choice and was then looked into (synth 8-13).
    Check,
    /// Clean: no choice has used it ([`REPORT`], [`BENCH_REPORT`]).
    Report,
    /// Not assigned (140 and up): free for new dev or report ranges.
    Unassigned,
}

/// The role of a seed (the same for both generators: a seed is spent for both once either
/// used it).
pub fn role(seed: u64) -> SeedRole {
    match seed {
        8..=13 => SeedRole::Check,
        120..=122 => SeedRole::Dev,
        s if REPORT.contains(&s) || BENCH_REPORT.contains(&s) => SeedRole::Report,
        0..=99 => SeedRole::Dev,
        _ => SeedRole::Unassigned,
    }
}

/// One sentence for a results header: whether `seeds` are all report seeds, and if not which
/// are not (so a reader knows the numbers are optimistic).
pub fn describe(seeds: &[u64]) -> String {
    let other: Vec<String> =
        seeds.iter().filter(|s| role(**s) != SeedRole::Report).map(u64::to_string).collect();
    if other.is_empty() {
        format!(
            "Every seed is a report seed ({}-{}): no design choice used them.",
            REPORT.start(),
            REPORT.end()
        )
    } else {
        format!(
            "Seeds {} are not report seeds ({}-{}; docs/results.md, Seeds): choices were made on \
             them, so these numbers are optimistic.",
            other.join(","),
            REPORT.start(),
            REPORT.end()
        )
    }
}

/// The "Seeds" section of docs/results.md: every range and what it was used for.
pub fn section(seeds: &[u64]) -> String {
    format!(
        "## Seeds\n\n{}\n\n\
         | seeds | role | used for |\n|---|---|---|\n\
         | 1-6 | dev | every default of `tpgp train` and the generalisation experiments \
         (docs/generalisation.md) |\n\
         | 0, 20, 21 | dev | the earlier results.md runs; failures on them were diagnosed and fixed |\n\
         | 7, 14-19, 22, 23 | dev | tests and diagnoses (e.g. a far-configuration failure on 14-19) |\n\
         | 8-13 | check | confirmed choices made on 1-6, then looked into |\n\
         | 24-99 | dev | reserved for new dev work (30-33: trials of `tpgp bench incremental` and `active`; 31-32 chose the warm start's iterations, 40 and then 30; 22-61 the classifier's reading of no variance change and its per-frame constant; 22-61 and, of the approach generator, 42-99 the offset for a frame without a goal; 22-41 the least progress; docs/generalisation.md) |\n\
         | 120-122 | dev | the first `tpgp bench incremental` run, seen before the warm start's iterations were chosen |\n\
         | 1-9 (approach generator) | dev | the hand-over fix (issue 17) and its tests |\n\
         | {}-{} | report | `tpgp bench paper` only: nothing chosen, tuned or diagnosed on them |\n\
         | {}-{} | report | the other benchmarks only: `tpgp bench incremental` 123-125 (40 warm-start iterations) and 129-131 (30) \
         (docs/incremental.md), `tpgp bench active` 126-128 (docs/active.md) |\n\n",
        describe(seeds),
        REPORT.start(),
        REPORT.end(),
        BENCH_REPORT.start(),
        BENCH_REPORT.end()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_and_description() {
        assert_eq!(role(0), SeedRole::Dev);
        assert_eq!(role(8), SeedRole::Check);
        assert_eq!(role(13), SeedRole::Check);
        assert_eq!(role(20), SeedRole::Dev);
        assert_eq!(role(100), SeedRole::Report);
        assert_eq!(role(119), SeedRole::Report);
        assert_eq!(role(120), SeedRole::Dev);
        assert_eq!(role(123), SeedRole::Report);
        assert_eq!(role(140), SeedRole::Unassigned);
        assert!(describe(&[100, 119]).starts_with("Every seed"));
        let d = describe(&[0, 100, 20]);
        assert!(d.contains("Seeds 0,20 are not"), "{d}");
        assert!(section(&[0]).contains("| 100-119 | report |"));
    }
}
