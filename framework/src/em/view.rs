//! The option model as a weighter sees it: the [`ModelView`] of an [`OptionModel`], whose
//! option posteriors come from the E-step.

use nalgebra::DMatrix;

use crate::data::Dataset;
use crate::em::{PreparedData, e_step};
use crate::error::Result;
use crate::model::OptionModel;
use crate::space::Space;
use crate::weighter::ModelView;

impl ModelView for OptionModel {
    fn options(&self) -> usize {
        OptionModel::options(self)
    }

    fn observation_space(&self) -> &Space {
        OptionModel::observation_space(self)
    }

    fn action_space(&self) -> &Space {
        OptionModel::action_space(self)
    }

    fn node_features(
        &self,
        node: &str,
        states: &DMatrix<f64>,
        place: &str,
    ) -> Result<DMatrix<f64>> {
        let r = self.graph().resolve(node, place)?;
        Ok(self.node_features_of(r, states)?.get(r).clone())
    }

    fn option_posteriors(&self, batch: &Dataset) -> Result<Vec<DMatrix<f64>>> {
        let prepared = PreparedData::new(self, batch)?;
        let e = e_step(self, &prepared)?;
        let k = OptionModel::options(self);
        Ok(e.posteriors
            .iter()
            .map(|p| DMatrix::from_fn(p.steps(), k, |t, o| p.option_marginal(t, o)))
            .collect())
    }
}
