//! The typed entry points of EM on an [`OptionModel`]: fit with the settings the model holds.

use crate::data::Dataset;
use crate::em::engine::{EmObserver, EmOutcome, Silent, fit};
use crate::error::Result;
use crate::model::OptionModel;
use crate::weighter::RlWeights;

impl OptionModel {
    /// Imitation learning: initialises the model from its seed and initialisation settings, then
    /// runs EM with its EM settings (Sect. 2.2; `em.restarts` independent initialisations, the
    /// one with the highest final log-likelihood kept). In imitation the log-likelihood never
    /// decreases from one report to the next, up to the components' regularisers.
    ///
    /// ```
    /// # use optinf_framework::{Dataset, OptionModel, Registry, Space, Trajectory};
    /// # fn demo(model: &mut OptionModel, data: &Dataset) -> optinf_framework::Result<()> {
    /// let outcome = model.fit(data)?;
    /// println!("log p(τ) = {} after {} EM iterations", outcome.log_likelihood(), outcome.iterations());
    /// # Ok(()) }
    /// ```
    pub fn fit(&mut self, data: &Dataset) -> Result<EmOutcome> {
        self.fit_with(data, None, &mut Silent)
    }

    /// [`fit`](Self::fit) with RL weights on the M-step (the paper's Table 1; `None` is
    /// imitation) and an observer of the loop.
    pub fn fit_with(
        &mut self,
        data: &Dataset,
        weights: Option<&RlWeights>,
        observer: &mut dyn EmObserver,
    ) -> Result<EmOutcome> {
        let init = self.init_spec().clone();
        let em = self.em_spec().clone();
        let seed = self.seed();
        fit(self, data, weights, &init, seed, &em, observer)
    }
}
