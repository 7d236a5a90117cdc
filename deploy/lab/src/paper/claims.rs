//! The claims table: every testable statement of the paper's results, the sentence of the paper
//! it comes from, the criterion it is held to, what was measured, and whether that reproduces
//! it. Criteria are fixed before the runs; a claim that is not reproduced stays in the table as
//! such. Where a criterion read more into its sentence than the sentence says, it stays too,
//! with its verdict, marked revised, next to a criterion that tests the sentence as written.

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
    /// Where the paper says it (section or caption), and the sentence, quoted.
    pub section: String,
    pub quote: String,
    /// The test it is held to.
    pub criterion: String,
    /// Set when this criterion read more into the sentence than it says and was revised: why,
    /// and the id of the criterion that replaces it. Its verdict stays in the table but does not
    /// count.
    pub revised: Option<String>,
    /// For an as-written criterion, the id of the criterion it replaces.
    pub replaces: Option<String>,
    /// What the runs gave, in words and numbers.
    pub measured: String,
    /// The numbers behind `measured`, by name (for scripts; NaN is written as null).
    pub values: BTreeMap<String, f64>,
    pub reproduced: bool,
    /// A comparison over trials or seeds whose difference is not significant (Welch's test or
    /// the 95 % interval, at 5 %): neither reproduced nor refuted.
    pub not_distinguishable: bool,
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
        let (section, quote) = super::sources::source(id).unwrap_or(("", ""));
        Self {
            id: id.to_owned(),
            figure: figure.to_owned(),
            claim: claim.to_owned(),
            section: section.to_owned(),
            quote: quote.to_owned(),
            criterion: criterion.to_owned(),
            revised: None,
            replaces: None,
            measured,
            values: values.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect(),
            reproduced,
            not_distinguishable: false,
        }
    }

    /// A claim whose verdict is a statistical test's `outcome`.
    #[must_use]
    pub fn tested(mut self, outcome: super::stats::Outcome) -> Self {
        use super::stats::Outcome;
        self.reproduced = outcome == Outcome::Holds;
        self.not_distinguishable = outcome == Outcome::NotDistinguishable;
        self
    }

    /// This claim's criterion read more into its sentence than it says (`because`); `next` is
    /// the criterion that tests the sentence as written (its id is this one's plus
    /// `.as-written`, and it quotes the same sentence). Returns both, the revised one first.
    #[must_use]
    pub fn revised(mut self, because: &str, mut next: Claim) -> [Claim; 2] {
        let id = format!("{}.as-written", self.id);
        self.revised = Some(format!("revised: {because}; tested as written by `{id}`"));
        next.id = id;
        next.replaces = Some(self.id.clone());
        next.figure.clone_from(&self.figure);
        next.claim.clone_from(&self.claim);
        next.section.clone_from(&self.section);
        next.quote.clone_from(&self.quote);
        [self, next]
    }
}

/// The whole table, as written to `claims.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimsTable {
    /// Whether this is the `--quick` suite (fewer seeds and trials, shorter runs).
    pub quick: bool,
    /// Claims reproduced and in all, each held to its current criterion (the as-written one
    /// where a criterion was revised).
    pub reproduced: usize,
    pub total: usize,
    /// The same under the first criteria (the revised ones instead of their as-written ones).
    pub reproduced_first_criteria: usize,
    /// Claims (current criteria) whose comparison over trials is not significant.
    pub not_distinguishable: usize,
    pub claims: Vec<Claim>,
}

impl ClaimsTable {
    #[must_use]
    pub fn new(quick: bool, claims: Vec<Claim>) -> Self {
        let current = claims.iter().filter(|c| c.revised.is_none());
        let first = claims.iter().filter(|c| c.replaces.is_none());
        Self {
            quick,
            reproduced: current.clone().filter(|c| c.reproduced).count(),
            total: current.clone().count(),
            not_distinguishable: current.filter(|c| c.not_distinguishable).count(),
            reproduced_first_criteria: first.filter(|c| c.reproduced).count(),
            claims,
        }
    }

    /// `claims.md`: one table row per criterion.
    #[must_use]
    pub fn markdown(&self) -> String {
        let mut md = String::from("# The paper's claims, tested\n\n");
        let revised = self.claims.iter().filter(|c| c.revised.is_some()).count();
        let _ = writeln!(
            md,
            "{} of {} claims reproduced{}{}. Each criterion was fixed before the runs; see the README's \"Reproducing the paper\" for the set-ups. Comparisons over trials or seeds are Welch's one-sided t test (or the 95 % interval of a mean), at 5 %.\n",
            self.reproduced,
            self.total,
            if self.not_distinguishable > 0 {
                format!(", {} not distinguishable", self.not_distinguishable)
            } else {
                String::new()
            },
            if self.quick { " (quick suite: fewer seeds and trials, shorter runs)" } else { "" }
        );
        if revised > 0 {
            let _ = writeln!(
                md,
                "{revised} criteria read more into the paper's sentence than it says. Each stays in the table with its verdict, marked revised, above the criterion that tests the sentence as written. Under the first criteria, {} of {} claims are reproduced.\n",
                self.reproduced_first_criteria, self.total
            );
        }
        md.push_str("| | figure | claim | the paper says | criterion | measured |\n|---|---|---|---|---|---|\n");
        for c in &self.claims {
            let mut verdict = (if c.reproduced {
                "✅ reproduced"
            } else if c.not_distinguishable {
                "≈ not distinguishable"
            } else {
                "❌ not reproduced"
            })
            .to_owned();
            if let Some(why) = &c.revised {
                verdict = format!("{verdict} ({why})");
            }
            let says = if c.quote.is_empty() { String::new() } else { format!("“{}” ({})", c.quote, c.section) };
            let _ = writeln!(
                md,
                "| {verdict} | {} | {} | {} | {} | {} |",
                cell(&c.figure),
                cell(&c.claim),
                cell(&says),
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
        assert!(md.contains("| ✅ reproduced | Fig. 1 | x \\| y |  | c | m |"));
        assert!(md.contains("| ❌ not reproduced | Fig. 2 | z |  | c d | m |"));
        let json = serde_json::to_value(&t).unwrap();
        assert_eq!(json["claims"][0]["values"], serde_json::json!({"v": 1.0}));
    }

    #[test]
    fn a_comparison_that_is_not_significant_is_neither_reproduced_nor_refuted() {
        use super::super::stats::Outcome;
        let claims = vec![
            Claim::new("a", "F", "x", "c", "m".into(), &[], true).tested(Outcome::NotDistinguishable),
            Claim::new("b", "F", "y", "c", "m".into(), &[], false).tested(Outcome::Holds),
            Claim::new("c", "F", "z", "c", "m".into(), &[], true).tested(Outcome::Fails),
        ];
        let t = ClaimsTable::new(false, claims);
        assert_eq!((t.reproduced, t.not_distinguishable, t.total), (1, 1, 3));
        let md = t.markdown();
        assert!(md.contains("1 of 3 claims reproduced, 1 not distinguishable."), "{md}");
        assert!(md.contains("| ≈ not distinguishable | F | x |"));
        assert!(md.contains("| ✅ reproduced | F | y |") && md.contains("| ❌ not reproduced | F | z |"));
    }

    #[test]
    fn a_revised_criterion_keeps_its_verdict_and_counts_as_its_replacement() {
        let strict =
            Claim::new("sim1.directional-consensus", "Fig. 1", "consensus", "p ≥ 0.8", "p = 0.2".into(), &[], false);
        let loose = Claim::new("x", "", "", "variance falls", "it does".into(), &[], true);
        let mut claims = strict.revised("the paper gives no level", loose).to_vec();
        claims.push(Claim::new("b", "Fig. 2", "z", "c", "m".into(), &[], false));
        let t = ClaimsTable::new(false, claims);
        assert_eq!((t.reproduced, t.total, t.reproduced_first_criteria), (1, 2, 0));
        let (old, new) = (&t.claims[0], &t.claims[1]);
        assert_eq!(new.id, "sim1.directional-consensus.as-written");
        assert_eq!(new.replaces.as_deref(), Some("sim1.directional-consensus"));
        assert!(
            old.revised.as_deref().unwrap().contains("tested as written by `sim1.directional-consensus.as-written`")
        );
        assert!(old.quote.contains("general directional consensus") && new.quote == old.quote);
        let md = t.markdown();
        assert!(md.contains("1 of 2 claims reproduced."), "{md}");
        assert!(md.contains("Under the first criteria, 0 of 2 claims are reproduced."), "{md}");
        assert!(md.contains("| ❌ not reproduced (revised: the paper gives no level; tested as written by"), "{md}");
    }
}
