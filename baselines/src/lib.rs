//! # optinf-baselines
//!
//! The baselines of the paper's Fig. 5 comparison (Sect. 5.2.1): flat ε-greedy Q-learning,
//! Q-Cut (Menache et al. 2002) and L-Cut (Şimşek et al. 2005) on the grid worlds, as
//! `docs/algorithms.md#baselines` states them. [`run_baseline`] runs one of them for a number of
//! episodes and reports the steps to goal per episode, the returns and the options it discovered.
//!
//! | module | what | `docs/algorithms.md` |
//! |---|---|---|
//! | [`experience`] | transitions, the grid dynamics without the 500-step limit, random walks | `#baselines`, `#grid-worlds` |
//! | [`options`] | deterministic options with initiation and target sets | `#baselines` |
//! | [`q_learning`] | the Q-table, ε-greedy with random ties, the learner's settings | `#smdp-q-learning` |
//! | [`smdp`] | SMDP Q-learning over primitives and options, Macro-Q and intra-option updates | `#smdp-q-learning` |
//! | [`replay`] | option policies by experience replay (empirical-model VI or reverse sweeps) | `#option-replay` |
//! | [`graph`] | the global transition counts `n(i, j)` | `#q-cut` |
//! | [`maxflow`] | exact s–t max-flow / min-cut on `f64` capacities (Dinic) | `#max-flow` |
//! | [`qcut`] | Q-Cut: cut procedure, ratio test, options, schedule, segmented Q-Cut | `#q-cut` |
//! | [`ncut`] | local graphs and the spectral directed normalized cut | `#ncut` |
//! | [`lcut`] | L-Cut: hits, the `t_o`/`t_p` test, neighbour suppression, options | `#l-cut` |
//!
//! The module docs tag where each rule comes from: **\[STD\]** a textbook algorithm (Sutton &
//! Barto; Sutton, Precup & Singh 1999; Shi & Malik 2000); **\[SRC\]** checked against a source we
//! could read (a paper's text or a reference implementation); **\[MEM\]** the Q-Cut or
//! L-Cut paper's method as far as it is known to us, not checked against the full text of that
//! paper; **\[OURS\]** our own choice where the sources say nothing (each one is a setting).
//!
//! A [`BaselineSpec`] names the baseline and holds its groups of settings
//! ([`LearnerSettings`], [`ReplaySettings`], [`QCutSettings`], [`LCutSettings`]; every field
//! has a default, unknown fields are refused). It reads and writes the JSON of a comparison's
//! `"baseline"` object, `{"type": "q_cut", "learner": {...}, "cut": {...}}`
//! ([`BaselineSpec::from_json`]), and [`BaselineSpec::schema`] is its JSON Schema:
//!
//! ```
//! use optinf_baselines::{BaselineSpec, LearnerSettings, QCutSettings, run_baseline};
//!
//! let spec = BaselineSpec::QCut {
//!     learner: LearnerSettings { epsilon: 0.2, ..Default::default() },
//!     replay: Default::default(),
//!     cut: QCutSettings { k_cut: 1, segmented: false, ..Default::default() },
//! };
//! let json = serde_json::to_value(&spec).unwrap();
//! assert_eq!(json["type"], "q_cut");
//! assert_eq!(BaselineSpec::from_json(&json).unwrap(), spec);
//!
//! let world = optinf_envs::GridWorld::named("two_rooms").unwrap();
//! let run = run_baseline(&spec, &world, 3, 7).unwrap();
//! assert_eq!(run.steps_to_goal.len(), 3);
//! ```
//!
//! Episodes start in the map's start cell and run until the goal or `learner.t_max` primitive
//! steps (10 000); the world's reward function is used as it is (see [`experience`]).
//! Random streams (all from the run's seed, [`optinf_framework::rng::seeded`]): the ε-greedy
//! choices, the moves, and the tie-breaks of the option policies each have their own, so the
//! same seed gives the same [`BaselineRun`].

pub mod experience;
pub mod graph;
pub mod lcut;
pub mod maxflow;
pub mod ncut;
pub mod options;
pub mod q_learning;
pub mod qcut;
pub mod replay;
pub mod smdp;

use std::collections::BTreeMap;

use optinf_envs::GridWorld;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::rng::seeded;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use experience::GridDynamics;
use lcut::LCutDiscovery;
use qcut::{NewOption, QCutDiscovery};
use smdp::Agent;

pub use lcut::LCutSettings;
pub use q_learning::{LearnerSettings, OptionQInit};
pub use qcut::QCutSettings;
pub use replay::{ReplayMethod, ReplaySettings};

/// Which baseline to run, with its settings (module docs). JSON: `{"type": "q_learning" |
/// "q_cut" | "l_cut", "learner": {..}, "replay": {..}, "cut": {..}}`, every group optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BaselineSpec {
    /// Flat ε-greedy Q-learning over the primitives (the same learner with no options).
    QLearning {
        /// The learner (`docs/algorithms.md#smdp-q-learning`; its option fields are not used). Optional: every field has a default.
        #[serde(default)]
        learner: LearnerSettings,
    },
    /// Q-Cut (`docs/algorithms.md#q-cut`): options from s–t minimum cuts of the global transition
    /// graph.
    QCut {
        /// The learner over primitives and options. Optional: every field has a default.
        #[serde(default)]
        learner: LearnerSettings,
        /// The option policies' experience replay. Optional: every field has a default.
        #[serde(default)]
        replay: ReplaySettings,
        /// The cuts, their acceptance and their schedule. Optional: every field has a default.
        #[serde(default)]
        cut: QCutSettings,
    },
    /// L-Cut (`docs/algorithms.md#l-cut`): subgoals from normalized cuts of each episode's local
    /// graph.
    LCut {
        /// The learner over primitives and options. Optional: every field has a default.
        #[serde(default)]
        learner: LearnerSettings,
        /// The option policies' experience replay. Optional: every field has a default.
        #[serde(default)]
        replay: ReplaySettings,
        /// The local cuts and the subgoal test. Optional: every field has a default.
        #[serde(default)]
        cut: LCutSettings,
    },
}

impl BaselineSpec {
    /// Flat Q-learning with the defaults.
    pub fn q_learning() -> Self {
        BaselineSpec::QLearning {
            learner: LearnerSettings::default(),
        }
    }

    /// Q-Cut with the defaults.
    pub fn q_cut() -> Self {
        BaselineSpec::QCut {
            learner: LearnerSettings::default(),
            replay: ReplaySettings::default(),
            cut: QCutSettings::default(),
        }
    }

    /// L-Cut with the defaults.
    pub fn l_cut() -> Self {
        BaselineSpec::LCut {
            learner: LearnerSettings::default(),
            replay: ReplaySettings::default(),
            cut: LCutSettings::default(),
        }
    }

    /// `q_learning`, `q_cut` or `l_cut`.
    pub fn kind(&self) -> &'static str {
        match self {
            BaselineSpec::QLearning { .. } => "q_learning",
            BaselineSpec::QCut { .. } => "q_cut",
            BaselineSpec::LCut { .. } => "l_cut",
        }
    }

    /// The learner's settings.
    pub fn learner(&self) -> &LearnerSettings {
        match self {
            BaselineSpec::QLearning { learner }
            | BaselineSpec::QCut { learner, .. }
            | BaselineSpec::LCut { learner, .. } => learner,
        }
    }

    /// Reads and validates a spec (errors name the field and the fix).
    pub fn from_json(value: &serde_json::Value) -> Result<Self> {
        let spec: BaselineSpec =
            serde_json::from_value(value.clone()).map_err(|e| SpecError::InvalidParams {
                place: "baseline".into(),
                kind: value
                    .get("type")
                    .and_then(|t| t.as_str())
                    .unwrap_or("?")
                    .to_string(),
                message: format!("{e}; known types: q_learning, q_cut, l_cut"),
            })?;
        spec.validate()?;
        Ok(spec)
    }

    /// The JSON Schema of a baseline spec (a comparison's `"baseline"` object): one of the
    /// three kinds, each with its groups of settings, every field described; unknown fields
    /// are refused. Made with the project's generator
    /// ([`optinf_framework::settings::schema_generator`]), so it can be embedded in a larger
    /// document.
    pub fn schema() -> serde_json::Value {
        let mut schema = optinf_framework::settings::schema_generator()
            .into_root_schema_for::<BaselineSpec>()
            .to_value();
        if let Some(object) = schema.as_object_mut() {
            object.remove("$schema");
        }
        schema
    }

    /// Checks every setting before any work starts.
    pub fn validate(&self) -> Result<(), SpecError> {
        let place = format!("baseline.{}", self.kind());
        self.learner().validate(&format!("{place}.learner"))?;
        match self {
            BaselineSpec::QLearning { .. } => Ok(()),
            BaselineSpec::QCut { replay, cut, .. } => {
                replay.validate(&format!("{place}.replay"))?;
                cut.validate(&format!("{place}.cut"))
            }
            BaselineSpec::LCut { replay, cut, .. } => {
                replay.validate(&format!("{place}.replay"))?;
                cut.validate(&format!("{place}.cut"))
            }
        }
    }
}

/// An option a baseline discovered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscoveredOption {
    /// The 0-based episode at whose end it was created (it is available from episode
    /// `episode + 1` on).
    pub episode: usize,
    /// `I_o`, increasing cell indices.
    pub initiation: Vec<usize>,
    /// `T_o`, increasing cell indices.
    pub targets: Vec<usize>,
    /// `q_cut` or `l_cut`.
    pub kind: String,
    /// Q-Cut: `cut_value`, `ratio`, `ratio_threshold`, `ratio_cut`, side sizes, `depth`, `sink`,
    /// `cut_arcs`, `policy`; L-Cut: `subgoal`, `n_v`, `n_h`, `hit_ratio`, `policy`; both the
    /// replay's `replay_sweeps` and `unseen_states`. `policy` is a list of `[state, action]`.
    pub detail: serde_json::Value,
}

/// The result of [`run_baseline`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineRun {
    /// Primitive steps per episode until the goal, `t_max` when the episode hit the cap.
    pub steps_to_goal: Vec<usize>,
    /// Undiscounted return per episode.
    pub returns: Vec<f64>,
    /// The options created, in order.
    pub options: Vec<DiscoveredOption>,
    /// Counters: `episodes`, `total_steps`, `goal_episodes`, `option_calls`, `option_steps`,
    /// `options`; Q-Cut: `cut_tries`, `cuts_examined`, `cuts_accepted`, `duplicate_cuts`;
    /// L-Cut: `local_graphs`, `accepted_splits`, `subgoals`.
    pub diagnostics: BTreeMap<String, f64>,
}

/// Random stream of the ε-greedy choices.
pub const STREAM_CHOICES: u64 = 0xBA5E_0001;
/// Random stream of the moves.
pub const STREAM_MOVES: u64 = 0xBA5E_0002;
/// Random stream of the option policies' tie-breaks.
pub const STREAM_OPTIONS: u64 = 0xBA5E_0003;

enum Discovery {
    None,
    QCut(Box<QCutDiscovery>),
    LCut(Box<LCutDiscovery>),
}

/// Runs `spec` on `world` for `episodes` episodes from seed `seed` (module docs).
///
/// Errors: invalid settings (named), or `episodes = 0`.
pub fn run_baseline(
    spec: &BaselineSpec,
    world: &GridWorld,
    episodes: usize,
    seed: u64,
) -> Result<BaselineRun> {
    spec.validate()?;
    if episodes == 0 {
        return Err(Error::input(
            "run_baseline",
            "episodes = 0: give at least 1 episode",
        ));
    }
    let dynamics = GridDynamics::new(world);
    let (cells, start, goal) = (dynamics.cells(), dynamics.start(), dynamics.goal());
    let learner = spec.learner().clone();
    let t_max = learner.t_max;
    let mut agent = Agent::new(learner, cells);
    let mut discovery =
        match spec {
            BaselineSpec::QLearning { .. } => Discovery::None,
            BaselineSpec::QCut { replay, cut, .. } => Discovery::QCut(Box::new(
                QCutDiscovery::new(cut.clone(), replay.clone(), cells, goal),
            )),
            BaselineSpec::LCut { replay, cut, .. } => Discovery::LCut(Box::new(
                LCutDiscovery::new(cut.clone(), replay.clone(), cells, goal),
            )),
        };
    let mut choice_rng = seeded(seed, STREAM_CHOICES);
    let mut move_rng = seeded(seed, STREAM_MOVES);
    let mut option_rng = seeded(seed, STREAM_OPTIONS);
    let mut run = BaselineRun {
        steps_to_goal: Vec::with_capacity(episodes),
        returns: Vec::with_capacity(episodes),
        options: Vec::new(),
        diagnostics: BTreeMap::new(),
    };
    let (mut total_steps, mut goal_episodes, mut option_calls, mut option_steps) =
        (0usize, 0usize, 0usize, 0usize);
    for e in 0..episodes {
        let out = agent.run_episode(&dynamics, start, &mut choice_rng, &mut move_rng);
        run.steps_to_goal
            .push(if out.reached_goal { out.steps() } else { t_max });
        run.returns.push(out.ret);
        total_steps += out.steps();
        goal_episodes += usize::from(out.reached_goal);
        option_calls += out.option_calls;
        option_steps += out.option_steps;
        let made: Vec<NewOption> = match &mut discovery {
            Discovery::None => Vec::new(),
            Discovery::QCut(q) => q.after_episode(e, start, &out.transitions, &mut option_rng)?,
            Discovery::LCut(l) => l.after_episode(e, &out.transitions, &mut option_rng)?,
        };
        for new in made {
            agent.add_option(new.option);
            run.options.push(new.info);
        }
    }
    let d = &mut run.diagnostics;
    d.insert("episodes".into(), episodes as f64);
    d.insert("total_steps".into(), total_steps as f64);
    d.insert("goal_episodes".into(), goal_episodes as f64);
    d.insert("option_calls".into(), option_calls as f64);
    d.insert("option_steps".into(), option_steps as f64);
    d.insert("options".into(), run.options.len() as f64);
    match &discovery {
        Discovery::None => {}
        Discovery::QCut(q) => {
            d.insert("cut_tries".into(), q.tries as f64);
            d.insert("cuts_examined".into(), q.cuts_examined as f64);
            d.insert("cuts_accepted".into(), q.cuts_accepted as f64);
            d.insert("duplicate_cuts".into(), q.duplicates as f64);
        }
        Discovery::LCut(l) => {
            d.insert("local_graphs".into(), l.local_graphs as f64);
            d.insert("accepted_splits".into(), l.accepted_splits as f64);
            d.insert("subgoals".into(), l.subgoals().len() as f64);
        }
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn specs_parse_with_defaults_and_refuse_unknown_fields() {
        let s = BaselineSpec::from_json(&json!({"type": "l_cut"})).unwrap();
        assert_eq!(s, BaselineSpec::l_cut());
        let s = BaselineSpec::from_json(&json!({"type": "q_cut", "cut": {"q_min": 5}})).unwrap();
        let BaselineSpec::QCut { cut, .. } = &s else {
            panic!()
        };
        assert_eq!(cut.q_min, 5.0);
        assert_eq!(cut.k_cut, 5);
        for bad in [
            json!({"type": "q_cut", "cut": {"qmin": 5}}),
            json!({"type": "q_cut", "alpha": 0.1}),
            json!({"type": "z_cut"}),
            json!({"type": "q_learning", "learner": {"alpha": "x"}}),
        ] {
            assert!(BaselineSpec::from_json(&bad).is_err(), "{bad}");
        }
        let e = BaselineSpec::from_json(&json!({"type": "l_cut", "cut": {"t_p": 2}}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("baseline.l_cut.cut.t_p"), "{e}");
        let round = serde_json::to_value(BaselineSpec::q_cut()).unwrap();
        assert_eq!(
            BaselineSpec::from_json(&round).unwrap(),
            BaselineSpec::q_cut()
        );
    }

    #[test]
    fn public_types_are_send_and_sync() {
        fn check<T: Send + Sync + Unpin>() {}
        check::<BaselineSpec>();
        check::<BaselineRun>();
        check::<DiscoveredOption>();
        check::<QCutDiscovery>();
        check::<LCutDiscovery>();
        check::<Agent>();
    }

    #[test]
    fn zero_episodes_is_an_error() {
        let world = GridWorld::named("two_rooms").unwrap();
        assert!(run_baseline(&BaselineSpec::q_learning(), &world, 0, 1).is_err());
    }
}
