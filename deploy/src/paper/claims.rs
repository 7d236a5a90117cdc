//! The claims table: every testable statement of the paper's results, the criterion it is held
//! to, what was measured, and whether that reproduces it. Criteria are fixed before the runs;
//! a claim that is not reproduced stays in the table as such.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

/// One claim of the paper and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    /// Stable identifier, e.g. `connectivity.stmr-lambda2-zero`.
    pub id: String,
    /// The paper's figure (or section) the claim is about.
    pub figure: String,
    /// The claim, as the paper states it (paraphrased closely).
    pub claim: String,
    /// The test it is held to.
    pub criterion: String,
    /// What the runs gave, in words and numbers.
    pub measured: String,
    /// The numbers behind `measured`, by name (for scripts; NaN is written as null).
    pub values: BTreeMap<String, f64>,
    pub reproduced: bool,
}

impl Claim {
    /// A claim with its verdict; `values` are (name, number) pairs.
    #[must_use]
    pub fn new(
        id: &str,
        figure: &str,
        claim: &str,
        criterion: &str,
        measured: String,
        values: &[(&str, f64)],
        reproduced: bool,
    ) -> Self {
        Self {
            id: id.to_owned(),
            figure: figure.to_owned(),
            claim: claim.to_owned(),
            criterion: criterion.to_owned(),
            measured,
            values: values.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect(),
            reproduced,
        }
    }
}

/// The whole table, as written to `claims.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimsTable {
    /// Whether this is the `--quick` suite (fewer seeds and trials, shorter runs).
    pub quick: bool,
    pub reproduced: usize,
    pub total: usize,
    pub claims: Vec<Claim>,
}

impl ClaimsTable {
    #[must_use]
    pub fn new(quick: bool, claims: Vec<Claim>) -> Self {
        Self { quick, reproduced: claims.iter().filter(|c| c.reproduced).count(), total: claims.len(), claims }
    }

    /// `claims.md`: one table row per claim.
    #[must_use]
    pub fn markdown(&self) -> String {
        let mut md = String::from("# The paper's claims, tested\n\n");
        let _ = writeln!(
            md,
            "{} of {} claims reproduced{}. Each criterion was fixed before the runs; see the README's \"Reproducing the paper\" for the set-ups.\n",
            self.reproduced,
            self.total,
            if self.quick { " (quick suite: fewer seeds and trials, shorter runs)" } else { "" }
        );
        md.push_str("| | figure | claim | criterion | measured |\n|---|---|---|---|---|\n");
        for c in &self.claims {
            let verdict = if c.reproduced { "✅ reproduced" } else { "❌ not reproduced" };
            let _ = writeln!(
                md,
                "| {verdict} | {} | {} | {} | {} |",
                cell(&c.figure),
                cell(&c.claim),
                cell(&c.criterion),
                cell(&c.measured)
            );
        }
        md
    }
}

/// A table cell: no line breaks, pipes escaped.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_counts_and_escapes() {
        let claims = vec![
            Claim::new("a", "Fig. 1", "x | y", "c", "m".into(), &[("v", 1.0)], true),
            Claim::new("b", "Fig. 2", "z", "c\nd", "m".into(), &[], false),
        ];
        let t = ClaimsTable::new(true, claims);
        assert_eq!((t.reproduced, t.total), (1, 2));
        let md = t.markdown();
        assert!(md.contains("1 of 2 claims reproduced (quick suite"));
        assert!(md.contains("| ✅ reproduced | Fig. 1 | x \\| y | c | m |"));
        assert!(md.contains("| ❌ not reproduced | Fig. 2 | z | c d | m |"));
        let json = serde_json::to_value(&t).unwrap();
        assert_eq!(json["claims"][0]["values"], serde_json::json!({"v": 1.0}));
    }
}
