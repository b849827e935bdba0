//! Warnings of an EM run: places where the data cannot support the model as specified, but a fit
//! still exists (a variance at its floor, an option without data, RL weights that carry no
//! information). EM goes on with a documented fallback and records a typed [`EmWarning`] whose
//! message says what happened and what to do. Where no fit exists at all (a trajectory the model
//! gives probability zero, NaN in the data) EM stops with a typed error instead.
//!
//! The engine collects the warnings of a run in [`EmOutcome::warnings`](crate::em::EmOutcome),
//! each kind once per option or node (the first occurrence), and the CLI and the experiment
//! runner print them once per fit.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::em::prepared::PreparedData;
use crate::model::OptionModel;
use crate::space::Space;
use crate::weighter::RlWeights;

/// Feature values above this in magnitude are reported as [`EmWarning::HugeFeatures`].
pub const HUGE_FEATURE: f64 = 1e8;
/// A feature column that is not identically zero but whose values all stay below this in
/// magnitude is reported as [`EmWarning::TinyFeatures`] (the default ridge and L2 strengths,
/// 1e-6 and 1e-2 samples, are then larger than the column's contribution to the normal
/// equations, so the fit effectively ignores it).
pub const TINY_FEATURE: f64 = 1e-6;
/// RL weights whose effective sample size (Σ w)² / Σ w² is below this are reported as
/// [`EmWarning::ConcentratedRlWeights`].
pub const MIN_EFFECTIVE_STEPS: f64 = 2.0;

/// Something the data could not support; EM went on with the fallback the message names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "warning", rename_all = "snake_case")]
pub enum EmWarning {
    /// Every RL weight is zero (every log-weight is −∞): no M-step was taken.
    ZeroRlWeights {
        /// Steps in the batch.
        steps: usize,
    },
    /// The RL weights concentrate on a handful of steps.
    ConcentratedRlWeights {
        /// (Σ w)² / Σ w².
        effective_steps: f64,
        /// Steps in the batch.
        steps: usize,
    },
    /// A sub-policy's variance (an eigenvalue of its covariance) was raised to its floor.
    VarianceAtFloor {
        /// The option.
        option: usize,
        /// The component kind.
        kind: String,
        /// Steps with positive weight in the fit.
        samples: usize,
        /// True when every action with positive weight is the same.
        identical_actions: bool,
        /// Variances (eigenvalues) raised.
        raised: usize,
        /// Action dimensions.
        dims: usize,
        /// The floor of the variance (min_std²).
        floor: f64,
    },
    /// An option's posterior mass fell below `min_option_mass`: its sub-policy and termination
    /// kept their parameters.
    UnusedOption {
        /// The option.
        option: usize,
        /// Its posterior mass (expected number of steps).
        mass: f64,
        /// The threshold.
        min_option_mass: f64,
    },
    /// No trajectory has a second step, so no termination decision was observed: the
    /// terminations keep their parameters.
    NoTerminationData {
        /// Trajectories in the data set.
        trajectories: usize,
    },
    /// Feature values so large that probabilities saturate and normal equations lose precision.
    HugeFeatures {
        /// The feature node.
        node: String,
        /// Its column.
        column: usize,
        /// The largest magnitude.
        max_abs: f64,
    },
    /// A feature column so small that the regularisers dominate it.
    TinyFeatures {
        /// The feature node.
        node: String,
        /// Its column.
        column: usize,
        /// The largest magnitude.
        max_abs: f64,
    },
    /// A fit held values of one of its parameters at a bound (a fit's
    /// [`FitNote::ParameterAtBound`](crate::component::FitNote::ParameterAtBound)).
    ParameterAtBound {
        /// The component's place, e.g. `sub_policy[1]`.
        component: String,
        /// The component kind.
        kind: String,
        /// The parameter.
        parameter: String,
        /// Values held at the bound.
        raised: usize,
        /// Values of the parameter.
        count: usize,
        /// The bound.
        bound: f64,
    },
}

impl EmWarning {
    /// Two warnings of the same kind about the same option or node (the engine keeps the first).
    pub fn same_subject(&self, other: &EmWarning) -> bool {
        use EmWarning::*;
        match (self, other) {
            (VarianceAtFloor { option: a, .. }, VarianceAtFloor { option: b, .. })
            | (UnusedOption { option: a, .. }, UnusedOption { option: b, .. }) => a == b,
            (
                ParameterAtBound {
                    component: a,
                    parameter: i,
                    ..
                },
                ParameterAtBound {
                    component: b,
                    parameter: j,
                    ..
                },
            ) => a == b && i == j,
            (
                HugeFeatures {
                    node: a, column: i, ..
                },
                HugeFeatures {
                    node: b, column: j, ..
                },
            )
            | (
                TinyFeatures {
                    node: a, column: i, ..
                },
                TinyFeatures {
                    node: b, column: j, ..
                },
            ) => a == b && i == j,
            _ => std::mem::discriminant(self) == std::mem::discriminant(other),
        }
    }
}

impl fmt::Display for EmWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EmWarning::ZeroRlWeights { steps } => write!(
                f,
                "RL weights are all zero on the {steps} steps of the batch: M-step skipped, parameters kept; check the weighter's temperature or returns"
            ),
            EmWarning::ConcentratedRlWeights {
                effective_steps,
                steps,
            } => write!(
                f,
                "RL weights concentrate on {effective_steps:.2} effective steps of {steps}: the M-step fits essentially one sample; lower the weighter's greediness (e.g. a smaller REPS epsilon) or collect more episodes"
            ),
            EmWarning::VarianceAtFloor {
                option,
                kind,
                samples,
                identical_actions,
                raised,
                dims,
                floor,
            } => {
                if *identical_actions && *samples == 1 {
                    write!(
                        f,
                        "option {option} of sub_policy ({kind}): fitted to a single step; variance held at the floor {floor:e} (min_std²); give the option more data"
                    )
                } else if *identical_actions {
                    write!(
                        f,
                        "option {option} of sub_policy ({kind}): all {samples} actions identical; variance held at the floor {floor:e} (min_std²); raise min_std if the actions are really noisy"
                    )
                } else {
                    write!(
                        f,
                        "option {option} of sub_policy ({kind}): {raised} of {dims} variances below the floor on {samples} steps, held at {floor:e} (min_std²); the data show (almost) no spread in that direction"
                    )
                }
            }
            EmWarning::UnusedOption {
                option,
                mass,
                min_option_mass,
            } => write!(
                f,
                "option {option} has posterior mass {mass:.3e} < min_option_mass {min_option_mass:e}: its sub-policy and termination kept their parameters; use fewer options or another initialisation"
            ),
            EmWarning::NoTerminationData { trajectories } => write!(
                f,
                "none of the {trajectories} trajectories has a second step: no termination was observed, the terminations keep their parameters; record longer trajectories"
            ),
            EmWarning::HugeFeatures {
                node,
                column,
                max_abs,
            } => write!(
                f,
                "feature values up to {max_abs:.1e} in column {column} of node `{node}`: probabilities saturate and least squares loses precision; scale the inputs or set the space bounds (and read them through a polynomial or fourier node)"
            ),
            EmWarning::ParameterAtBound {
                component,
                kind,
                parameter,
                raised,
                count,
                bound,
            } => write!(
                f,
                "{component} ({kind}): {raised} of {count} values of `{parameter}` held at their bound {bound:e}; the data weighted to this component (few or identical samples) ask for a value beyond it — give the option more data, or change the bound in the spec if the data are right"
            ),
            EmWarning::TinyFeatures {
                node,
                column,
                max_abs,
            } => write!(
                f,
                "feature values at most {max_abs:.1e} in column {column} of node `{node}`: the ridge and L2 terms dominate, so the fit ignores this column; scale the inputs or set the space bounds"
            ),
        }
    }
}

/// Adds `w` unless a warning of the same kind about the same subject is already there.
pub(crate) fn push_unique(list: &mut Vec<EmWarning>, w: EmWarning) {
    if !list.iter().any(|x| x.same_subject(&w)) {
        list.push(w);
    }
}

/// Warnings about the data before any fit: feature magnitudes of the nodes the components read,
/// trajectories too short for terminations, RL weights that are all zero or concentrated.
pub fn data_warnings(
    model: &OptionModel,
    data: &PreparedData,
    weights: Option<&RlWeights>,
) -> Vec<EmWarning> {
    let mut out = Vec::new();
    let graph = model.graph();
    let mut nodes = vec![model.activation().node];
    nodes.extend(model.terminations().iter().map(|b| b.node));
    nodes.extend(model.sub_policies().iter().map(|b| b.node));
    let mut seen = Vec::new();
    for node in nodes {
        if seen.contains(&node) {
            continue;
        }
        seen.push(node);
        if matches!(graph.space(node), Space::Discrete { .. }) {
            continue;
        }
        let phi = data.features().get(node);
        for (j, col) in phi.column_iter().enumerate() {
            let max_abs = col.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let name = graph.name(node).to_string();
            if max_abs > HUGE_FEATURE {
                push_unique(
                    &mut out,
                    EmWarning::HugeFeatures {
                        node: name,
                        column: j,
                        max_abs,
                    },
                );
            } else if max_abs > 0.0 && max_abs < TINY_FEATURE {
                push_unique(
                    &mut out,
                    EmWarning::TinyFeatures {
                        node: name,
                        column: j,
                        max_abs,
                    },
                );
            }
        }
    }
    if (0..data.trajectories()).all(|i| data.span(i).1 < 2) {
        out.push(EmWarning::NoTerminationData {
            trajectories: data.trajectories(),
        });
    }
    if let Some(w) = weights {
        let steps = data.total_steps();
        let max = w
            .log_weights
            .iter()
            .flat_map(|v| v.iter().copied())
            .fold(f64::NEG_INFINITY, f64::max);
        if max == f64::NEG_INFINITY {
            out.push(EmWarning::ZeroRlWeights { steps });
        } else {
            let (mut s1, mut s2) = (0.0, 0.0);
            for x in w.log_weights.iter().flat_map(|v| v.iter()) {
                let e = (x - max).exp();
                s1 += e;
                s2 += e * e;
            }
            let effective_steps = s1 * s1 / s2;
            if effective_steps < MIN_EFFECTIVE_STEPS && steps as f64 >= MIN_EFFECTIVE_STEPS {
                out.push(EmWarning::ConcentratedRlWeights {
                    effective_steps,
                    steps,
                });
            }
        }
    }
    out
}
