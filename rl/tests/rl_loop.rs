//! The RL loop of Table 1 on a small grid world with a reward-to-go weighter: the policy improves,
//! a run is a function of its seed, and a failure names the RL iteration and the component.

#![allow(clippy::unwrap_used)]

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{DMatrix, DVector};
use optinf_components::CategoricalSubPolicy;
use optinf_framework::component::{
    ComponentContext, FitReport, Parametric, SampleWeights, SubPolicy,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::em::initialize_restart;
use optinf_framework::registry::{EnvironmentContext, Origin, Params, Registry};
use optinf_framework::space::Space;
use optinf_framework::spec::InitSpec;
use optinf_framework::weighter::ModelView;
use optinf_framework::{Dataset, OptionModel, Result, RlWeights, Weighter};
use optinf_rl::restarts::{Candidate, Chosen, RestartSettings, choose_start};
use optinf_rl::rl_loop::{RlIteration, RlProgress, RlSettings, run_rl, run_rl_from};
use rand::Rng;
use serde_json::{Value, json};

/// w_t = exp(β · return-to-go / T): reward-weighted regression on the return still to come.
#[derive(Debug)]
struct RewardToGo {
    beta: f64,
}

impl Weighter for RewardToGo {
    fn kind(&self) -> &str {
        "reward_to_go"
    }
    fn weights(
        &mut self,
        batch: &Dataset,
        _: &dyn ModelView,
        _: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let w = batch
            .trajectories()
            .iter()
            .map(|t| {
                let r = t.rewards().unwrap();
                let mut togo = vec![0.0; r.len()];
                let mut acc = 0.0;
                for i in (0..r.len()).rev() {
                    acc += r[i];
                    togo[i] = acc;
                }
                DVector::from_iterator(r.len(), togo.into_iter().map(|g| self.beta * g / 100.0))
            })
            .collect();
        Ok(RlWeights::new(w))
    }
    fn to_spec(&self) -> Value {
        json!({"beta": self.beta})
    }
}

const MAP: &str = ".....G\n......\n......\n......\n......\nS.....\n";

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    optinf_envs::register(&mut r).unwrap();
    r
}

fn run(seed: u64, iterations: usize) -> Vec<optinf_rl::rl_loop::RlIteration> {
    run_with(
        &registry(),
        "categorical",
        &mut RewardToGo { beta: 5.0 },
        seed,
        iterations,
    )
    .unwrap()
}

/// The loop on the 6×6 grid with sub-policies of `sub_policy`'s kind and the weighter `w`.
fn run_with(
    reg: &Registry,
    sub_policy: &str,
    w: &mut dyn Weighter,
    seed: u64,
    iterations: usize,
) -> Result<Vec<optinf_rl::rl_loop::RlIteration>> {
    run_model(reg, sub_policy, w, seed, iterations, false).map(|(reports, _, _)| reports)
}

/// The 6×6 grid of these tests.
fn grid_env(reg: &Registry) -> Result<Box<dyn optinf_framework::env::Environment>> {
    reg.build_environment(
        "grid",
        &json!({"map_text": MAP, "steps": 100}),
        &EnvironmentContext {
            place: "env".into(),
        },
    )
}

/// The two-option model on the grid with sub-policies of `sub_policy`'s kind, initialised as
/// restart `restart` of `seed` (restart 0 is what `initialize` gives).
fn grid_model(reg: &Registry, sub_policy: &str, seed: u64, restart: usize) -> OptionModel {
    let env = grid_env(reg).unwrap();
    let spec = json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular", "init_prob": 0.5},
        "sub_policy": {"type": sub_policy}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "test").unwrap();
    let mut model = OptionModel::build(
        &spec,
        reg,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap();
    initialize_restart(
        &mut model,
        None,
        &InitSpec::Perturb { scale: 0.5 },
        seed,
        restart,
    )
    .unwrap();
    model
}

/// The loop's settings of these tests.
fn grid_settings(iterations: usize, skip_unconverged: bool) -> RlSettings {
    RlSettings {
        iterations,
        episodes: 10,
        em_iterations: 1,
        damping: 0.5,
        reuse: 1,
        min_option_mass: 1e-3,
        evaluation_every: 0,
        evaluation_episodes: 20,
        skip_unconverged,
        restarts: None,
    }
}

/// [`run_with`] with `skip_unconverged` set as given; also gives the initial and final model.
fn run_model(
    reg: &Registry,
    sub_policy: &str,
    w: &mut dyn Weighter,
    seed: u64,
    iterations: usize,
    skip_unconverged: bool,
) -> Result<(
    Vec<optinf_rl::rl_loop::RlIteration>,
    OptionModel,
    OptionModel,
)> {
    let make_env = || grid_env(reg);
    let mut model = grid_model(reg, sub_policy, seed, 0);
    let initial = OptionModel::build(&model.to_spec(), reg, None, None).unwrap();
    let settings = grid_settings(iterations, skip_unconverged);
    let reports = run_rl(&mut model, &make_env, w, &settings, seed, &mut |_: &_| {
        Ok(())
    })?;
    Ok((reports, initial, model))
}

/// Reports without their wall times (the only part of a report that is not a function of the
/// seed).
fn timeless(mut reports: Vec<RlIteration>) -> Vec<RlIteration> {
    for r in &mut reports {
        r.seconds = 0.0;
    }
    reports
}

/// Restarts of the initialisation (`docs/algorithms.md#rl-restarts`): each candidate's score is
/// the mean training return of the last `window` of its L₀ iterations, run alone; the highest
/// goes on; and its continuation is, report for report and bit for bit, the full run from its
/// initialisation alone — including the evaluation schedule, which the shortened run must not
/// change (L₀ = 4 is not a multiple of `evaluation_every` = 3).
#[test]
fn the_chosen_restart_goes_on_as_the_run_from_its_initialisation() {
    let reg = registry();
    let make_env = || grid_env(&reg);
    let seed = 7;
    let mut settings = grid_settings(8, false);
    settings.evaluation_every = 3;
    let restarts = RestartSettings {
        candidates: 3,
        iterations: 4,
        window: 2,
    };
    let alone = |c: usize, iterations: usize| {
        let mut model = grid_model(&reg, "categorical", seed, c);
        let s = RlSettings {
            iterations,
            ..settings.clone()
        };
        let reports = run_rl(
            &mut model,
            &make_env,
            &mut RewardToGo { beta: 5.0 },
            &s,
            seed,
            &mut |_: &_| Ok(()),
        )
        .unwrap();
        (reports, model)
    };
    let mut make = |c: usize| -> Result<Candidate> {
        Ok(Candidate {
            model: grid_model(&reg, "categorical", seed, c),
            weighter: Box::new(RewardToGo { beta: 5.0 }),
        })
    };
    let chosen = choose_start(&mut make, &make_env, &settings, &restarts, seed).unwrap();
    let scores: Vec<f64> = (0..3)
        .map(|c| {
            let (reports, _) = alone(c, 8);
            (reports[2].training.average_return + reports[3].training.average_return) / 2.0
        })
        .collect();
    assert_eq!(chosen.report.scores, scores);
    assert!(
        scores[1] != scores[0] || scores[2] != scores[0],
        "{scores:?}"
    );
    let best = (0..3)
        .max_by(|a, b| scores[*a].total_cmp(&scores[*b]).then(b.cmp(a)))
        .unwrap();
    assert_eq!(chosen.report.chosen, best);
    let Chosen {
        mut candidate,
        progress,
        ..
    } = chosen;
    assert!(progress.reports[3].evaluation.is_none());
    let reports = run_rl_from(
        &mut candidate.model,
        &make_env,
        candidate.weighter.as_mut(),
        &settings,
        seed,
        progress,
        &mut |_: &RlIteration| Ok(()),
        &mut |_: &RlProgress, _: &OptionModel, _: &dyn Weighter| Ok(()),
        None,
    )
    .unwrap();
    let (expected, model) = alone(best, 8);
    assert_eq!(timeless(reports), timeless(expected));
    assert_eq!(candidate.model.snapshot(), model.snapshot());
}

/// Out-of-range restart settings are refused before any work, naming the field.
#[test]
fn restart_settings_out_of_range_name_the_field() {
    let cases = [
        (0, 4, 2, "rl.restarts.candidates"),
        (3, 8, 2, "rl.restarts.iterations"),
        (3, 0, 1, "rl.restarts.iterations"),
        (3, 4, 5, "rl.restarts.window"),
    ];
    for (candidates, iterations, window, place) in cases {
        let mut settings = grid_settings(8, false);
        settings.restarts = Some(RestartSettings {
            candidates,
            iterations,
            window,
        });
        let e = settings.validate().unwrap_err().to_string();
        assert!(e.contains(place), "{e}");
    }
}

/// The reward-to-go weights, reported as those of a dual that did not converge.
#[derive(Debug)]
struct Unconverged(RewardToGo);

impl Weighter for Unconverged {
    fn kind(&self) -> &str {
        "unconverged"
    }
    fn weights(
        &mut self,
        batch: &Dataset,
        m: &dyn ModelView,
        rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let mut w = self.0.weights(batch, m, rng)?;
        w.diagnostics.insert("converged".into(), 0.0);
        Ok(w)
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

#[test]
fn an_update_from_an_unconverged_dual_is_skipped_when_asked() {
    let reg = registry();
    let parameters = |m: &OptionModel| m.snapshot();
    let (reports, initial, last) = run_model(
        &reg,
        "categorical",
        &mut Unconverged(RewardToGo { beta: 5.0 }),
        5,
        3,
        true,
    )
    .unwrap();
    assert!(
        reports
            .iter()
            .all(|r| r.diagnostics.get("skipped") == Some(&1.0))
    );
    assert_eq!(
        parameters(&last),
        parameters(&initial),
        "a skipped update changed the policy"
    );
    // Without the setting the same weights are applied.
    let (reports, initial, last) = run_model(
        &reg,
        "categorical",
        &mut Unconverged(RewardToGo { beta: 5.0 }),
        5,
        3,
        false,
    )
    .unwrap();
    assert!(
        reports
            .iter()
            .all(|r| !r.diagnostics.contains_key("skipped"))
    );
    assert_ne!(parameters(&last), parameters(&initial));
}

#[test]
fn the_policy_improves_on_a_small_grid() {
    let reports = run(3, 25);
    let first = reports[0].training.steps_to_goal;
    let last = reports.last().unwrap().evaluation.as_ref().unwrap();
    // A uniformly random policy needs far more than the 10 steps of the shortest path (the
    // 6×6 open grid, 0.8 success); the learned one must at least halve the first iteration's.
    assert!(
        last.steps_to_goal < 0.5 * first,
        "steps to goal {first} → {}",
        last.steps_to_goal
    );
    assert!(
        last.terminated > 0.9,
        "goal reached in {} of evaluation episodes",
        last.terminated
    );
}

#[test]
fn a_run_is_a_function_of_its_seed() {
    let a = run(5, 3);
    let b = run(5, 3);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.training, y.training);
        assert_eq!(x.log_likelihood.to_bits(), y.log_likelihood.to_bits());
    }
    let c = run(6, 3);
    assert_ne!(a[0].training, c[0].training);
}

/// A weighter that fails on its `fail_on`-th call.
#[derive(Debug)]
struct FailsOnCall {
    calls: usize,
    fail_on: usize,
}

impl Weighter for FailsOnCall {
    fn kind(&self) -> &str {
        "fails_on_call"
    }
    fn weights(
        &mut self,
        batch: &Dataset,
        m: &dyn ModelView,
        r: &mut dyn Rng,
    ) -> Result<RlWeights> {
        self.calls += 1;
        if self.calls == self.fail_on {
            return Err(optinf_framework::Error::input(
                "the weights",
                "planted failure",
            ));
        }
        RewardToGo { beta: 5.0 }.weights(batch, m, r)
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

/// A categorical sub-policy whose `fit` fails on its own second call, that is in the second RL
/// iteration (one EM iteration fits each option once), and counts every call in a counter shared
/// by the options.
#[derive(Debug)]
struct FailsOnSecondFit(
    CategoricalSubPolicy,
    AtomicUsize,
    std::sync::Arc<AtomicUsize>,
);

impl Parametric for FailsOnSecondFit {
    fn kind(&self) -> &str {
        "fails_on_second_fit"
    }
    fn to_spec(&self) -> Value {
        self.0.to_spec()
    }
    fn parameters(&self) -> Vec<f64> {
        self.0.parameters()
    }
    fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        self.0.set_parameters(p)
    }
}

impl SubPolicy for FailsOnSecondFit {
    fn input_dim(&self) -> usize {
        self.0.input_dim()
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        self.0.log_prob(phi, actions)
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        self.0.sample(phi_row, rng)
    }
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        self.0.mean_action(phi_row)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        self.2.fetch_add(1, Ordering::SeqCst);
        if self.1.fetch_add(1, Ordering::SeqCst) == 1 {
            return Err(optinf_framework::Error::input("the fit", "planted failure"));
        }
        self.0.fit(phi, actions, weights)
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

#[test]
fn a_failure_names_the_rl_iteration_and_the_weighter() {
    let e = run_with(
        &registry(),
        "categorical",
        &mut FailsOnCall {
            calls: 0,
            fail_on: 3,
        },
        1,
        5,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("RL iteration 3")
            && e.contains("weighter `fails_on_call`")
            && e.contains("planted failure"),
        "{e}"
    );
}

#[test]
fn a_failure_in_the_m_step_names_the_rl_iteration_and_the_option() {
    let mut reg = registry();
    let fits = std::sync::Arc::new(AtomicUsize::new(0));
    let shared = fits.clone();
    reg.registrar(Origin::built_in("rl_loop test"))
        .sub_policy(
            "fails_on_second_fit",
            "fit fails on its second call",
            move |_: &Params<'_>, c: &ComponentContext| {
                let Space::Discrete { n } = c.action_space else {
                    unreachable!("the grid's actions are discrete")
                };
                Ok(Box::new(FailsOnSecondFit(
                    CategoricalSubPolicy::uniform(n, c.input_space.dim(), 0.01),
                    AtomicUsize::new(0),
                    shared.clone(),
                )) as Box<dyn SubPolicy>)
            },
        )
        .unwrap();
    let e = run_with(
        &reg,
        "fails_on_second_fit",
        &mut RewardToGo { beta: 5.0 },
        1,
        5,
    )
    .unwrap_err()
    .to_string();
    // Iteration 1 fits both options' sub-policies (calls 1 and 2); in iteration 2 both fits fail
    // (calls 3 and 4; the M-step runs its fits side by side, and nothing runs after the failed
    // M-step). The error is the first in option order, whichever fit failed first.
    assert_eq!(fits.load(Ordering::SeqCst), 4);
    assert!(
        e.contains("RL iteration 2")
            && e.contains("M-step of option 0, sub_policy[0]")
            && e.contains("planted failure"),
        "{e}"
    );
}
