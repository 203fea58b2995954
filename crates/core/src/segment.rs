//! From per-step predicate values to labelled segments.
//!
//! A domain states its predicates (named booleans evaluated at every step of a
//! demonstration) and an ordered list of [`Rule`]s: the first rule whose conditions all hold
//! labels the step, a step no rule matches stays unlabelled. Maximal runs of one label become
//! [`Segment`]s; runs shorter than the minimum length are dropped (the 2016 prototype dropped
//! runs under 2 steps).
//!
//! ```
//! use skillplan_core::segment::{PredicateTable, Rule, Segmenter};
//! let seg = Segmenter::new(
//!     &["in_gate", "past_edge"],
//!     vec![
//!         Rule::new("DONE").when("past_edge", true),
//!         Rule::new("PASS").when("in_gate", true),
//!         Rule::new("MOVE"),
//!     ],
//!     2,
//! ).unwrap();
//! let t = PredicateTable::from_rows(2, &[
//!     [false, false], [false, false], [true, false], [true, false], [false, false], [false, true], [false, true],
//! ].concat()).unwrap();
//! let s = seg.segment(&t).unwrap();
//! let labels: Vec<_> = s.iter().map(|s| (s.label.as_str(), s.start, s.end)).collect();
//! // The single MOVE step at index 4 is shorter than 2 and is dropped.
//! assert_eq!(labels, [("MOVE", 0, 2), ("PASS", 2, 4), ("DONE", 5, 7)]);
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Predicate values of a demonstration: `n_steps` rows of `n_predicates` booleans.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PredicateTable {
    n_predicates: usize,
    values: Vec<bool>,
}

impl PredicateTable {
    /// From row-major values.
    pub fn from_rows(n_predicates: usize, values: &[bool]) -> Result<Self> {
        if n_predicates == 0 {
            return Err(Error::Empty {
                what: "predicate list",
            });
        }
        if values.len() % n_predicates != 0 {
            return Err(Error::Dimension {
                what: format!("predicate values as rows of {n_predicates} (remainder)"),
                expected: 0,
                got: values.len() % n_predicates,
            });
        }
        Ok(Self {
            n_predicates,
            values: values.to_vec(),
        })
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.values.len() / self.n_predicates
    }

    /// Number of predicates.
    pub fn n_predicates(&self) -> usize {
        self.n_predicates
    }

    /// The values at step `i`.
    pub fn step(&self, i: usize) -> &[bool] {
        &self.values[i * self.n_predicates..(i + 1) * self.n_predicates]
    }
}

/// One labelling rule: `label` applies when every `(predicate, value)` condition holds.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rule {
    /// The label it gives.
    pub label: String,
    /// Conditions on named predicates.
    pub conditions: Vec<(String, bool)>,
}

impl Rule {
    /// A rule with no conditions (it matches every step).
    pub fn new(label: impl Into<String>) -> Self {
        Self {
            label: label.into(),
            conditions: Vec::new(),
        }
    }

    /// Adds the condition `predicate == value`.
    pub fn when(mut self, predicate: impl Into<String>, value: bool) -> Self {
        self.conditions.push((predicate.into(), value));
        self
    }
}

/// A maximal run of steps `start..end` with one label.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    /// The label.
    pub label: String,
    /// First step.
    pub start: usize,
    /// One past the last step.
    pub end: usize,
}

impl Segment {
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether it has no step.
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
}

/// Rules resolved against a predicate list.
#[derive(Clone, Debug)]
pub struct Segmenter {
    n_predicates: usize,
    rules: Vec<(String, Vec<(usize, bool)>)>,
    min_len: usize,
}

impl Segmenter {
    /// Resolves the rules' predicate names; an unknown name is an error.
    pub fn new(predicates: &[&str], rules: Vec<Rule>, min_len: usize) -> Result<Self> {
        let mut resolved = Vec::with_capacity(rules.len());
        for r in rules {
            let mut conds = Vec::with_capacity(r.conditions.len());
            for (name, v) in &r.conditions {
                let idx =
                    predicates
                        .iter()
                        .position(|p| p == name)
                        .ok_or_else(|| Error::NotFound {
                            kind: "predicate",
                            name: format!("{name} (in the rule for {})", r.label),
                            available: predicates.iter().map(|s| s.to_string()).collect(),
                        })?;
                conds.push((idx, *v));
            }
            resolved.push((r.label, conds));
        }
        Ok(Self {
            n_predicates: predicates.len(),
            rules: resolved,
            min_len,
        })
    }

    /// The label index (into the rules) of every step, `None` where no rule matches.
    pub fn label_steps(&self, table: &PredicateTable) -> Result<Vec<Option<usize>>> {
        if table.n_predicates() != self.n_predicates {
            return Err(Error::Dimension {
                what: "predicates per step".into(),
                expected: self.n_predicates,
                got: table.n_predicates(),
            });
        }
        Ok((0..table.n_steps())
            .map(|i| {
                let s = table.step(i);
                self.rules
                    .iter()
                    .position(|(_, conds)| conds.iter().all(|&(p, v)| s[p] == v))
            })
            .collect())
    }

    /// The labelled segments, in step order, without the runs shorter than the minimum.
    pub fn segment(&self, table: &PredicateTable) -> Result<Vec<Segment>> {
        let labels = self.label_steps(table)?;
        let mut out = Vec::new();
        let mut start = 0;
        for i in 1..=labels.len() {
            if i == labels.len() || labels[i] != labels[start] {
                if let Some(r) = labels[start]
                    && i - start >= self.min_len
                {
                    out.push(Segment {
                        label: self.rules[r].0.clone(),
                        start,
                        end: i,
                    });
                }
                start = i;
            }
        }
        Ok(out)
    }
}
