//! # optinf-rl
//!
//! Reinforcement learning on top of the option-model EM (the paper's Sect. 3 and Table 1). This
//! crate holds the **RL weighters**: each turns a batch of rollouts into one RL weight w_t per
//! step, which the M-step multiplies into every sample weight (Sect. 3.2). [`register`] adds them
//! to a registry, exactly as a plugin would; a spec chooses one by kind.
//!
//! | kind | module | what | settings | the paper; `docs/algorithms.md` |
//! |---|---|---|---|---|
//! | `q_learning` | [`q_learning`] | tabular Q-learning, w = exp((Q − V)/η) | [`QLearningSettings`] | Sect. 3.1; `#q-learning`, `#advantage-weights` |
//! | `lspi` | [`lspi`] | LSTDQ / LSPI on tabular or feature-node features, same Q → w | [`LspiSettings`] | Sect. 3.1; `#lspi`, `#lstdq`, `#advantage-weights` |
//! | `reps` | [`reps`] | step-based REPS with value features, KL bound ε | [`RepsSettings`] | `#reps` |
//! | `hireps` | [`hireps`] | HiREPS: KL bound ε and entropy bound κ on the responsibilities | [`HiRepsSettings`] | Eq. 19–20; `#hireps` |
//!
//! Each kind's settings struct holds the fields of its spec object (besides `"type"`), with the
//! same names and defaults; its doc comments are the descriptions of its JSON Schema. The
//! registry parses a spec object into it and checks it before the factory runs; a Rust program
//! builds a weighter from it, here through the registry (or directly, e.g.
//! [`QLearning::from_settings`]):
//!
//! ```
//! use optinf_framework::conformance::plugin::StandInModel;
//! use optinf_framework::registry::{Registry, WeighterContext};
//! use optinf_framework::{Actions, Dataset, Space, Trajectory, rng::seeded, settings::KindSettings};
//! use optinf_rl::QLearningSettings;
//!
//! let mut registry = Registry::new();
//! optinf_rl::register(&mut registry).unwrap();
//! let settings = QLearningSettings { alpha: 0.5, ..Default::default() };
//! let (observation_space, action_space) = (Space::discrete(2), Space::discrete(2));
//! let ctx = WeighterContext { place: "weighter".into(), options: 1, observation_space, action_space };
//! let spec = serde_json::to_value(&settings).unwrap(); // {"alpha": 0.5, "gamma": 0.99, ...}
//! let mut weighter = registry.build_weighter(QLearningSettings::KIND, &spec, &ctx).unwrap();
//! // Two steps in state 0: action 1 earns 1, then action 0 (the last step: no successor).
//! let steps = Trajectory::from_rows(&[vec![0.0], vec![0.0]], Actions::Discrete(vec![1, 0]));
//! let steps = steps.unwrap().with_rewards(vec![1.0, 0.0]).unwrap();
//! let batch = Dataset::new(Space::discrete(2), Space::discrete(2), vec![steps]).unwrap();
//! // Q-learning reads no model: a stand-in gives the spaces.
//! let w = weighter.weights(&batch, &StandInModel::new(&ctx), &mut seeded(0, 0)).unwrap();
//! assert_eq!(w.log_weights[0].as_slice(), [0.0, -0.5]); // (Q − max_a Q)/η, Q(0, 1) = 0.5
//! ```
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
pub mod restarts;
pub mod transitions;

use optinf_framework::data::Dataset;
use optinf_framework::error::{DataError, SpecError};
use optinf_framework::registry::{Origin, Registry};
use optinf_framework::space::Space;

pub use advantage::ValueBaseline;
pub use hireps::{HiReps, HiRepsSettings};
pub use lspi::{Lspi, LspiSettings};
pub use q_learning::{QLearning, QLearningSettings};
pub use reps::{Reps, RepsSettings};
pub use transitions::Transitions;

/// Registers this crate's weighters, each with its settings struct (the registry parses and
/// checks a spec object into it before the factory runs, and publishes its JSON Schema).
pub fn register(registry: &mut Registry) -> optinf_framework::Result<()> {
    let mut r = registry.registrar(Origin::built_in("optinf-rl"));
    r.typed_weighter::<QLearningSettings>(
        "tabular Q-learning over the batch (persistent Q-table), w = exp((Q − V)/η)",
        QLearning::boxed,
    )?;
    r.typed_weighter::<LspiSettings>(
        "least-squares policy iteration on tabular or feature-node features, w = exp((Q − V)/η)",
        Lspi::boxed,
    )?;
    r.typed_weighter::<RepsSettings>(
        "step-based REPS: w ∝ exp(δ_v/η) under a KL bound ε, value features from a node",
        Reps::boxed,
    )?;
    r.typed_weighter::<HiRepsSettings>(
        "HiREPS: REPS with an entropy bound κ on the option responsibilities (sharpened posteriors)",
        HiReps::boxed,
    )?;
    Ok(())
}

/// An invalid setting of weighter `kind` at `place`.
pub(crate) fn invalid_params(place: &str, kind: &str, message: String) -> SpecError {
    SpecError::InvalidParams {
        place: place.to_string(),
        kind: kind.to_string(),
        message,
    }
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
