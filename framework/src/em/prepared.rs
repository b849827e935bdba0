//! A data set prepared for a model: every feature node the components read evaluated once on all trajectories stacked
//! one after the other. Features do not change during EM, so every iteration reuses them, and each
//! component is called once per iteration on the whole batch (which keeps a plugin boundary cheap).

use crate::data::{Actions, Dataset};
use crate::error::{Error, InferenceError, Result};
use crate::graph::FeatureSet;
use crate::model::OptionModel;
use nalgebra::DMatrix;

/// Stacked features and actions of a data set, with the trajectory boundaries.
#[derive(Debug, Clone)]
pub struct PreparedData {
    features: FeatureSet,
    actions: Actions,
    starts: Vec<usize>,
}

impl PreparedData {
    /// Evaluates the model's feature graph on every trajectory of `data`, after checking that the
    /// data fit the model: its spaces, and any recorded latent options in `0..K`.
    pub fn new(model: &OptionModel, data: &Dataset) -> Result<Self> {
        if data.observation_space() != model.observation_space() {
            return Err(crate::error::DataError::SpaceMismatch {
                what: "data and model".into(),
                space_name: "observation",
                data: data.observation_space().describe(),
                other_name: "the model".into(),
                other: model.observation_space().describe(),
            }
            .into());
        }
        if data.action_space() != model.action_space() {
            return Err(crate::error::DataError::SpaceMismatch {
                what: "data and model".into(),
                space_name: "action",
                data: data.action_space().describe(),
                other_name: "the model".into(),
                other: model.action_space().describe(),
            }
            .into());
        }
        data.check_latent_options(model.options())?;
        let d = data.observation_space().dim();
        let total = data.total_steps();
        let mut states = DMatrix::zeros(total, d);
        let mut starts = Vec::with_capacity(data.len() + 1);
        let mut row = 0;
        for t in data.trajectories() {
            starts.push(row);
            states.rows_mut(row, t.len()).copy_from(t.states());
            row += t.len();
        }
        starts.push(row);
        let actions = Actions::concat(data.trajectories().iter().map(|t| t.actions()))?;
        // The nodes the components read: nothing in EM reads the others.
        let features = model.component_features(&states)?;
        Ok(PreparedData {
            features,
            actions,
            starts,
        })
    }

    /// The stacked features.
    pub fn features(&self) -> &FeatureSet {
        &self.features
    }

    /// The stacked actions.
    pub fn actions(&self) -> &Actions {
        &self.actions
    }

    /// Number of trajectories.
    pub fn trajectories(&self) -> usize {
        self.starts.len() - 1
    }

    /// Total number of steps.
    pub fn total_steps(&self) -> usize {
        *self.starts.last().unwrap_or(&0)
    }

    /// The first row of trajectory `i` and its length.
    pub fn span(&self, i: usize) -> (usize, usize) {
        (self.starts[i], self.starts[i + 1] - self.starts[i])
    }

    /// True when stacked row `row` is the first step of its trajectory.
    pub fn is_start(&self, row: usize) -> bool {
        self.starts.binary_search(&row).is_ok()
    }

    /// The trajectory and step of a stacked row.
    pub fn locate(&self, row: usize) -> (usize, usize) {
        let i = match self.starts.binary_search(&row) {
            Ok(i) => i,
            Err(i) => i - 1,
        };
        let i = i.min(self.trajectories().saturating_sub(1));
        (i, row - self.starts[i])
    }

    /// Places an error about a stacked row at its trajectory and step.
    pub fn place_error(&self, err: Error) -> Error {
        match err {
            Error::Inference(InferenceError::BadTable {
                step,
                option,
                table,
                value,
                expected,
                ..
            }) => {
                let (trajectory, step) = self.locate(step);
                InferenceError::BadTable {
                    trajectory,
                    step,
                    option,
                    table,
                    value,
                    expected,
                }
                .into()
            }
            other => other,
        }
    }
}
