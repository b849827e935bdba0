//! # optinf-rl
//!
//! Reinforcement learning on top of the option-model EM (the paper's Sect. 3 and Table 1). This
//! crate holds the **RL weighters**: each turns a batch of rollouts into one RL weight w_t per
//! step, which the M-step multiplies into every sample weight (Sect. 3.2). [`register`] adds them
//! to a registry, exactly as a plugin would; a spec chooses one by kind.
//!
//! | kind | module | what | the paper; `docs/algorithms.md` |
//! |---|---|---|---|
//! | `q_learning` | [`q_learning`] | tabular Q-learning, w = exp((Q − V)/η) | Sect. 3.1; `#q-learning`, `#advantage-weights` |
//! | `lspi` | [`lspi`] | LSTDQ / LSPI on tabular or feature-node features, same Q → w | Sect. 3.1; `#lspi`, `#lstdq`, `#advantage-weights` |
//! | `reps` | [`reps`] | step-based REPS with value features, KL bound ε | `#reps` |
//! | `hireps` | [`hireps`] | HiREPS: KL bound ε and entropy bound κ on the responsibilities | Eq. 19–20; `#hireps` |
//!
//! Building blocks, public so that they can be tested and reused without a model:
//! [`transitions`] (the (s, a, r, s', done) samples of a batch), [`advantage`] (Q → log-weights and
//! the baseline V), [`lstdq`] (the dense and the structured tabular LSTDQ solvers), [`dual`] (the
//! REPS and HiREPS duals with analytic gradients and their solvers) and [`optim`] (the damped
//! Newton method and the bounded L-BFGS used for them).
//!
//! Weights are returned as log-weights ([`optinf_framework::RlWeights`]); −∞ is a weight of 0.
//! Every weighter reports what it achieved in `diagnostics` (REPS/HiREPS: `kl`, `eta`, and for
//! HiREPS `entropy`, `cross_entropy`, `kappa`, `xi`).
//!
//! ```
//! use optinf_framework::registry::Registry;
//! let mut registry = Registry::new();
//! optinf_rl::register(&mut registry).unwrap();
//! assert_eq!(registry.weighters().known(), ["hireps", "lspi", "q_learning", "reps"]);
//! ```

pub mod advantage;
pub mod dual;
pub mod hireps;
pub mod lspi;
pub mod lstdq;
pub mod optim;
pub mod q_learning;
pub mod reps;
pub mod transitions;

use optinf_framework::data::Dataset;
use optinf_framework::error::{DataError, Error, SpecError};
use optinf_framework::registry::{Origin, Registry};
use optinf_framework::space::Space;

pub use advantage::ValueBaseline;
pub use hireps::{HiReps, HiRepsSettings};
pub use lspi::{Lspi, LspiSettings};
pub use q_learning::{QLearning, QLearningSettings};
pub use reps::{Reps, RepsSettings};
pub use transitions::Transitions;

/// Registers this crate's weighters.
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let mut r = registry.registrar(Origin::built_in("optinf-rl"));
    r.weighter(
        "q_learning",
        "tabular Q-learning over the batch (persistent Q-table), w = exp((Q − V)/η)",
        q_learning::QLearning::build,
    )?;
    r.weighter(
        "lspi",
        "least-squares policy iteration on tabular or feature-node features, w = exp((Q − V)/η)",
        lspi::Lspi::build,
    )?;
    r.weighter(
        "reps",
        "step-based REPS: w ∝ exp(δ_v/η) under a KL bound ε, value features from a node",
        reps::Reps::build,
    )?;
    r.weighter(
        "hireps",
        "HiREPS: REPS with an entropy bound κ on the option responsibilities (sharpened posteriors)",
        hireps::HiReps::build,
    )?;
    Ok(())
}

/// An invalid setting of weighter `kind` at `place`.
pub(crate) fn invalid_params(place: &str, kind: &str, message: String) -> Error {
    SpecError::InvalidParams {
        place: place.to_string(),
        kind: kind.to_string(),
        message,
    }
    .into()
}

/// n of a `Discrete(n)` space, or an error saying the weighter needs one.
pub(crate) fn discrete_size(
    space: &Space,
    place: &str,
    kind: &str,
    which: &str,
) -> optinf_framework::Result<usize> {
    space.discrete_size().ok_or_else(|| {
        SpecError::SpaceMismatch {
            place: place.to_string(),
            message: format!(
                "weighter `{kind}` needs a Discrete {which} space, the environment's is {}",
                space.describe()
            ),
        }
        .into()
    })
}

/// Checks that a batch has the spaces the weighter was built for.
pub(crate) fn check_batch_spaces(
    batch: &Dataset,
    observation: &Space,
    action: &Space,
    place: &str,
) -> optinf_framework::Result<()> {
    for (name, data, want) in [
        ("observation", batch.observation_space(), observation),
        ("action", batch.action_space(), action),
    ] {
        if data != want {
            return Err(DataError::SpaceMismatch {
                what: place.to_string(),
                space_name: if name == "observation" {
                    "observation"
                } else {
                    "action"
                },
                data: data.describe(),
                other_name: "the weighter".into(),
                other: want.describe(),
            }
            .into());
        }
    }
    Ok(())
}

pub mod rl_loop;
