//! Component tables: what the E-step needs from the components, per step and option.
//!
//! For a trajectory s_1..s_T, a_1..a_T (`docs/algorithms.md#component-tables`):
//! * `log_lik[t][o]     = log π(a_t | s_t, o)`          sub-policy log-likelihood,
//! * `activation[t][o]  = π(o | s_t)`                    activation,
//! * `termination[t][o] = π(b_t = 1 | s_t, o_{t-1} = o)` termination of the option active before
//!   step t, evaluated at the NEW state s_t. The first row of a trajectory is not a decision
//!   (b_1 = 1 by convention): the E-step and Viterbi never read it, so its values (even NaN) do
//!   not matter, and [`OptionTables::new`] does not check the table's first row.
//!
//! Tables are stored step-major (`[t * K + o]`), so the recursions read contiguous memory. A
//! table may hold several trajectories one after the other; [`OptionTables::slice`] gives one.

use crate::error::InferenceError;

/// Step-major component tables of one or more trajectories.
#[derive(Debug, Clone, PartialEq)]
pub struct OptionTables {
    steps: usize,
    options: usize,
    log_lik: Vec<f64>,
    activation: Vec<f64>,
    termination: Vec<f64>,
}

/// A borrowed view of the tables of one trajectory.
#[derive(Debug, Clone, Copy)]
pub struct TablesRef<'a> {
    /// Number of steps T.
    pub steps: usize,
    /// Number of options K.
    pub options: usize,
    /// `log π(a_t | s_t, o)`, `[t * K + o]`.
    pub log_lik: &'a [f64],
    /// `π(o | s_t)`, `[t * K + o]`.
    pub activation: &'a [f64],
    /// `π(b_t = 1 | s_t, o_{t-1} = o)`, `[t * K + o]`; row 0 is never read.
    pub termination: &'a [f64],
}

impl TablesRef<'_> {
    /// Checks that the view has at least one step and option and tables of `steps × options`
    /// entries (a view built by hand, not by [`OptionTables::slice`], may not); `what` names the
    /// result in the message ("posterior", "path").
    pub fn check_shape(&self, what: &str) -> Result<(), InferenceError> {
        let (t_len, k) = (self.steps, self.options);
        if t_len == 0 {
            return Err(InferenceError::Shape {
                message: format!("a trajectory with no steps has no {what}"),
            });
        }
        let cells = t_len * k;
        let lens = [
            self.log_lik.len(),
            self.activation.len(),
            self.termination.len(),
        ];
        if k == 0 || lens.iter().any(|&n| n != cells) {
            return Err(InferenceError::Shape {
                message: format!(
                    "tables of {} / {} / {} entries for {t_len} steps × {k} options; build them \
                     with OptionTables::new, which checks their shapes",
                    lens[0], lens[1], lens[2]
                ),
            });
        }
        Ok(())
    }
}

impl OptionTables {
    /// Tables from step-major vectors of length `steps * options`, checked: log-likelihoods not NaN
    /// and not +inf; activation and termination probabilities in `[0, 1]`, except the first
    /// termination row, which no recursion reads (in a stacked table, the first rows of the later
    /// trajectories are checked like any other).
    pub fn new(
        steps: usize,
        options: usize,
        log_lik: Vec<f64>,
        activation: Vec<f64>,
        termination: Vec<f64>,
    ) -> Result<Self, InferenceError> {
        let n = steps * options;
        if options == 0 {
            return Err(InferenceError::Shape {
                message: "zero options; a model needs at least one".into(),
            });
        }
        for (name, len) in [
            ("log-likelihood", log_lik.len()),
            ("activation", activation.len()),
            ("termination", termination.len()),
        ] {
            if len != n {
                return Err(InferenceError::Shape {
                    message: format!(
                        "{name} table has {len} entries, expected {steps} steps × {options} options = {n}"
                    ),
                });
            }
        }
        let tables = OptionTables {
            steps,
            options,
            log_lik,
            activation,
            termination,
        };
        tables.check()?;
        Ok(tables)
    }

    fn check(&self) -> Result<(), InferenceError> {
        let k = self.options;
        // One branch-free pass per table decides; only on failure is the first bad entry searched
        // for, with the same tests in their plain form (`docs/algorithms.md#component-tables`).
        // NaN fails every comparison, so it fails both forms of each test.
        let lik_ok = self
            .log_lik
            .iter()
            .fold(true, |ok, &v| ok & (v < f64::INFINITY));
        let prob_ok = |ok: bool, v: &f64| ok & (0.0..=1.0).contains(v);
        let act_ok = self.activation.iter().fold(true, prob_ok);
        let term_ok = self.termination.iter().skip(k).fold(true, prob_ok);
        if lik_ok && act_ok && term_ok {
            return Ok(());
        }
        let bad = |i: usize, table: &'static str, value: f64, expected: &'static str| {
            InferenceError::BadTable {
                trajectory: 0,
                step: i / k,
                option: i % k,
                table,
                value,
                expected,
            }
        };
        for (i, &v) in self.log_lik.iter().enumerate() {
            if v.is_nan() || v == f64::INFINITY {
                return Err(bad(
                    i,
                    "log-likelihood",
                    v,
                    "a number ≤ +inf (−inf allowed)",
                ));
            }
        }
        for (i, &v) in self.activation.iter().enumerate() {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(i, "activation", v, "a probability in [0, 1]"));
            }
        }
        for (i, &v) in self.termination.iter().enumerate().skip(k) {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(i, "termination", v, "a probability in [0, 1]"));
            }
        }
        Ok(())
    }

    /// Total number of steps.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Number of options K.
    pub fn options(&self) -> usize {
        self.options
    }

    /// The whole table as one trajectory.
    pub fn as_ref(&self) -> TablesRef<'_> {
        self.slice(0, self.steps)
    }

    /// Steps `start..start + len` (one trajectory of a stacked table).
    pub fn slice(&self, start: usize, len: usize) -> TablesRef<'_> {
        let k = self.options;
        let r = start * k..(start + len) * k;
        TablesRef {
            steps: len,
            options: k,
            log_lik: &self.log_lik[r.clone()],
            activation: &self.activation[r.clone()],
            termination: &self.termination[r],
        }
    }
}
