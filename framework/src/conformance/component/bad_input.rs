//! The `bad_input` check, table-driven: each family lists its probes — a name, the method it
//! calls, and how to turn good arguments into bad ones — and every probe's call must return
//! `Err`: not `Ok`, and not a panic. The corruptions shared by every family (of the feature rows
//! and of the weights) are here; the families add their own (of targets and actions).

use nalgebra::DMatrix;

use crate::conformance::guard::{guard, run};
use crate::conformance::report::ConformanceReport;
use crate::data::Actions;

/// Data that come row by row with the feature rows (targets, actions), so that a probe can cut
/// them with the rows.
pub(super) trait Rows: Clone {
    /// Rows `start .. start + len`.
    fn slice_rows(&self, start: usize, len: usize) -> Self;
}

impl Rows for DMatrix<f64> {
    fn slice_rows(&self, start: usize, len: usize) -> Self {
        self.rows(start, len).into_owned()
    }
}

impl Rows for Vec<f64> {
    fn slice_rows(&self, start: usize, len: usize) -> Self {
        self[start..start + len].to_vec()
    }
}

impl Rows for Actions {
    fn slice_rows(&self, start: usize, len: usize) -> Self {
        self.slice(start, len)
    }
}

/// No data (feature maps).
impl Rows for () {
    fn slice_rows(&self, _: usize, _: usize) -> Self {}
}

/// The arguments of one call: feature rows, the family's data for them (targets or actions) and
/// one weight per row. A method that reads one row (`sample`, `mean_action`) reads row 0.
#[derive(Debug, Clone)]
pub(super) struct Args<D> {
    pub x: DMatrix<f64>,
    pub data: D,
    pub weights: Vec<f64>,
}

impl<D> Args<D> {
    /// Feature row 0.
    pub fn row(&self) -> Vec<f64> {
        self.x.row(0).iter().copied().collect()
    }
}

/// What a corruption may need to know of the model.
#[derive(Debug, Clone)]
pub(super) struct ProbeEnv {
    /// Number of options K.
    pub options: usize,
    /// The number of discrete actions (`None` for continuous actions and for feature maps).
    pub discrete_actions: Option<usize>,
}

/// Turns good arguments into bad ones; `false` when the probe does not apply (there is no
/// column to drop from a zero-width input).
pub(super) type Corrupt<D> = fn(&mut Args<D>, &ProbeEnv) -> bool;

/// One row of a family's probe table. The call must return `Err`.
pub(super) struct Probe<M, D> {
    /// What the report calls it, e.g. `fit with a NaN feature`.
    pub name: String,
    /// The method called.
    pub method: M,
    /// How the bad input is made.
    pub corrupt: Corrupt<D>,
}

/// A probe table row (shorter to read in the tables).
pub(super) fn probe<M, D>(name: impl Into<String>, method: M, corrupt: Corrupt<D>) -> Probe<M, D> {
    Probe {
        name: name.into(),
        method,
        corrupt,
    }
}

/// The methods of a learned component that a bad-input probe calls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Method {
    /// The family's output method (`log_probs`, `prob_terminate`, `log_prob`).
    Evaluate,
    /// `fit`.
    Fit,
    /// `sample` of one row (sub-policies).
    Sample,
    /// `mean_action` of one row (sub-policies).
    MeanAction,
}

/// What a method reads of the feature rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Reads {
    /// A batch `T × d` (`log_prob`, `fit`, `transform`, ...).
    Batch,
    /// One row (`sample`, `mean_action`).
    Row,
}

/// The probes of the feature rows that every method reading them gets: a NaN feature, one
/// column too many, one too few and (for a batch) an empty batch. `name` is the method's name
/// in the report.
pub(super) fn feature_probes<M: Copy, D: Rows>(
    name: &str,
    method: M,
    reads: Reads,
) -> Vec<Probe<M, D>> {
    let unit = match reads {
        Reads::Batch => "column",
        Reads::Row => "feature",
    };
    let mut table = vec![
        probe(format!("{name} with a NaN feature"), method, nan_feature),
        probe(
            format!("{name} with one {unit} too many"),
            method,
            extra_column,
        ),
        probe(
            format!("{name} with one {unit} too few"),
            method,
            missing_column,
        ),
    ];
    if reads == Reads::Batch {
        table.push(probe(
            format!("{name} of an empty batch"),
            method,
            empty_batch,
        ));
    }
    table
}

/// The probes of the weights of a fit (called `name` in the report): one weight too few, a
/// negative weight and a NaN weight.
pub(super) fn weight_probes<M: Copy, D>(name: &str, method: M) -> Vec<Probe<M, D>> {
    vec![
        probe(
            format!("{name} with one weight too few"),
            method,
            one_weight_too_few,
        ),
        probe(
            format!("{name} with a negative weight"),
            method,
            negative_weight,
        ),
        probe(format!("{name} with a NaN weight"), method, nan_weight),
    ]
}

/// A NaN in feature row 0, column 0.
fn nan_feature<D>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    a.x[(0, 0)] = f64::NAN;
    true
}

/// One column more than the input width.
fn extra_column<D>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    let (n, d) = a.x.shape();
    let mut y = DMatrix::zeros(n, d + 1);
    y.columns_mut(0, d).copy_from(&a.x);
    a.x = y;
    true
}

/// One column fewer than the input width (none left of a one-column input: as wrong a width).
fn missing_column<D>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    let d = a.x.ncols();
    if d == 0 {
        return false;
    }
    a.x = a.x.columns(0, d - 1).into_owned();
    true
}

/// No rows at all (with no data and no weights).
fn empty_batch<D: Rows>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    a.x = DMatrix::zeros(0, a.x.ncols());
    a.data = a.data.slice_rows(0, 0);
    a.weights.clear();
    true
}

/// One weight fewer than there are rows.
fn one_weight_too_few<D>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    a.weights.pop();
    true
}

/// Weight 0 is −1.
fn negative_weight<D>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    a.weights[0] = -1.0;
    true
}

/// Weight 0 is NaN.
fn nan_weight<D>(a: &mut Args<D>, _: &ProbeEnv) -> bool {
    a.weights[0] = f64::NAN;
    true
}

/// Runs the probes of `table` from the good arguments `good`: `call` makes a fresh object and
/// calls the probe's method on the bad arguments (its outer `Err` says the object could not be
/// made). Records `bad_input`.
pub(super) fn bad_input<M: Copy, D: Clone>(
    report: &mut ConformanceReport,
    table: &[Probe<M, D>],
    good: &Args<D>,
    env: &ProbeEnv,
    call: impl Fn(M, &Args<D>) -> Result<crate::Result<()>, String>,
) {
    run(report, "bad_input", || {
        let mut problems = Vec::new();
        let mut total = 0;
        for p in table {
            let mut args = good.clone();
            if !(p.corrupt)(&mut args, env) {
                continue;
            }
            total += 1;
            match guard(&p.name, || call(p.method, &args)) {
                Ok(Ok(Err(_))) => {}
                Ok(Ok(Ok(()))) => {
                    problems.push(format!("{} returned Ok; expected an error", p.name))
                }
                Ok(Err(e)) | Err(e) => problems.push(e),
            }
        }
        if problems.is_empty() {
            Ok(format!(
                "all {total} bad inputs (NaN, wrong width, empty batch, mismatched lengths) give errors"
            ))
        } else {
            Err(problems.join("; "))
        }
    });
}
