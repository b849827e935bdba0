//! EM with the continuous components: a softmax activation and logistic terminations on a squared
//! expansion, linear-Gaussian sub-policies on the state plus a constant (the paper's pendulum
//! setup, Sect. 5.1), fitted to data sampled from a known two-option model on a small shuttle
//! environment. EM must recover both sub-policies (up to permutation) and never lower the
//! log-likelihood.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use nalgebra::DMatrix;
use optinf_framework::data::{Action, Dataset};
use optinf_framework::em::{PreparedData, Silent, e_step, initialize, m_step, run_em};
use optinf_framework::env::{Environment, Step};
use optinf_framework::policy::ActionMode;
use optinf_framework::rng::{seeded, streams};
use optinf_framework::{OptionModel, Registry, Result, Space};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde_json::{Value, json};

/// A point on [−1, 1] pushed by the action: s' = clip(s + 0.05 a + 0.01 ε).
#[derive(Debug)]
struct Shuttle {
    s: f64,
}

impl Environment for Shuttle {
    fn kind(&self) -> &str {
        "shuttle"
    }
    fn observation_space(&self) -> Space {
        Space::boxed(vec![-1.0], vec![1.0])
    }
    fn action_space(&self) -> Space {
        Space::unbounded(1)
    }
    fn max_steps(&self) -> usize {
        200
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.s = -1.0 + 2.0 * rng.random::<f64>();
        Ok(vec![self.s])
    }
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        let a = action.to_row()[0];
        let e: f64 = StandardNormal.sample(rng);
        self.s = (self.s + 0.05 * a + 0.01 * e).clamp(-1.0, 1.0);
        Ok(Step {
            observation: vec![self.s],
            reward: 0.0,
            terminated: false,
            truncated: false,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    r
}

/// The sub-policies of the generating model: a = w₀ + w₁ s + σ ε.
const TRUE_W: [[f64; 2]; 2] = [[1.0, 0.5], [-1.0, 0.3]];
const TRUE_SD: [f64; 2] = [0.2, 0.3];

fn features() -> Value {
    json!({
        "quad": {"type": "polynomial", "input": "state", "degree": 2},
        "lin":  {"type": "polynomial", "input": "state", "degree": 1}
    })
}

/// Option 0 is activated left of 0 and pushes right; it ends past s ≈ 0.5. Option 1 mirrors it.
fn true_model(registry: &Registry) -> OptionModel {
    let spec = json!({
        "options": 2,
        "features": features(),
        "activation": {"type": "softmax", "features": "quad", "weights": [[0.0, -4.0, 0.0]]},
        "termination": [
            {"type": "logistic", "features": "quad", "weights": [0.0, 6.0, 0.0], "bias": -3.0},
            {"type": "logistic", "features": "quad", "weights": [0.0, -6.0, 0.0], "bias": -3.0}
        ],
        "sub_policy": [
            {"type": "linear_gaussian", "features": "lin", "weights": [TRUE_W[0]], "cov": [[TRUE_SD[0] * TRUE_SD[0]]]},
            {"type": "linear_gaussian", "features": "lin", "weights": [TRUE_W[1]], "cov": [[TRUE_SD[1] * TRUE_SD[1]]]}
        ],
        "init": {"type": "none"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "true model").unwrap();
    let env = Shuttle { s: 0.0 };
    OptionModel::build(
        &spec,
        registry,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap()
}

fn sample_data(model: &OptionModel, episodes: usize) -> Dataset {
    let mut env = Shuttle { s: 0.0 };
    let trajectories = (0..episodes)
        .map(|i| {
            let mut rng = seeded(77, streams::ROLLOUT_BASE + i as u64);
            model
                .rollout(&mut env, ActionMode::Sample, Some(200), &mut rng)
                .unwrap()
        })
        .collect();
    Dataset::new(env.observation_space(), env.action_space(), trajectories).unwrap()
}

fn log_likelihood(model: &OptionModel, data: &Dataset) -> f64 {
    let prepared = PreparedData::new(model, data).unwrap();
    e_step(model, &prepared).unwrap().log_likelihood
}

/// The sampled data and, per true option, the states at which it was active (from the latent
/// path of the rollouts).
fn data_and_latent_states(registry: &Registry) -> (OptionModel, Dataset, [Vec<f64>; 2]) {
    let truth = true_model(registry);
    let data = sample_data(&truth, 25);
    assert_eq!(data.total_steps(), 5000);
    // Both options are used: thousands of steps and dozens of switches in each.
    let mut states = [Vec::new(), Vec::new()];
    let mut switches = 0;
    for t in data.trajectories() {
        let latent = t.latent().unwrap();
        for (step, o) in latent.options.iter().enumerate() {
            states[*o].push(t.states()[(step, 0)]);
            switches += usize::from(step > 0 && latent.terminations[step]);
        }
    }
    assert!(
        states[0].len() > 1000 && states[1].len() > 1000,
        "{} / {}",
        states[0].len(),
        states[1].len()
    );
    assert!(switches > 50, "{switches} switches");
    (truth, data, states)
}

/// The fit spec; `l2` for the activation and terminations, `ridge` for the sub-policies.
fn fit_spec(l2: f64, ridge: f64, iterations: usize) -> optinf_framework::ModelSpec {
    fit_spec_with_gain_tolerance(l2, ridge, iterations, 1e-3)
}

/// [`fit_spec`] with the activation's and the termination's `gain_tolerance` (the stopping rule
/// made for EM, `docs/algorithms.md#em-newton-stop`; 1e-3 is the default, 0 the exact M-step).
fn fit_spec_with_gain_tolerance(
    l2: f64,
    ridge: f64,
    iterations: usize,
    gain_tolerance: f64,
) -> optinf_framework::ModelSpec {
    let spec = json!({
        "options": 2,
        "seed": 3,
        "features": features(),
        "activation": {"type": "softmax", "features": "quad", "l2": l2, "gain_tolerance": gain_tolerance},
        "termination": {"type": "logistic", "features": "quad", "init_prob": 0.2, "l2": l2,
                        "gain_tolerance": gain_tolerance},
        "sub_policy": {"type": "linear_gaussian", "features": "lin", "ridge": ridge},
        "init": {"type": "kmeans"},
        "em": {"iterations": iterations, "tolerance": 1e-10}
    });
    OptionModel::parse_spec(&spec.to_string(), "fit spec").unwrap()
}

/// The fit model of `spec`, initialised on `data` (k-means), and the data prepared for it.
fn initialized(
    spec: &optinf_framework::ModelSpec,
    registry: &Registry,
    data: &Dataset,
) -> (OptionModel, PreparedData) {
    let mut model = OptionModel::for_data(spec, registry, data).unwrap();
    initialize(&mut model, Some(data), &spec.init, spec.seed).unwrap();
    let prepared = PreparedData::new(&model, data).unwrap();
    (model, prepared)
}

/// Both fitted sub-policies against the true ones, up to permutation. Tolerances: five standard
/// errors of a least-squares fit to the steps each option really generated (the latent path),
/// SE(w_k) = σ √[(Φ_oᵀΦ_o)⁻¹]_kk with Φ_o = [1, s] on those steps, and SE(σ²) = σ² √(2/N_o)
/// plus the ML bias 2σ²/N_o.
fn assert_sub_policies_recovered(model: &OptionModel, states: &[Vec<f64>; 2]) {
    let fitted: Vec<(Vec<f64>, f64)> = (0..2)
        .map(|o| {
            let p = model.sub_policies()[o].component.parameters();
            (vec![p[0], p[1]], p[2])
        })
        .collect();
    let dist = |a: &[f64], b: &[f64; 2]| (a[0] - b[0]).abs() + (a[1] - b[1]).abs();
    let perm = if dist(&fitted[0].0, &TRUE_W[0]) + dist(&fitted[1].0, &TRUE_W[1])
        <= dist(&fitted[0].0, &TRUE_W[1]) + dist(&fitted[1].0, &TRUE_W[0])
    {
        [0, 1]
    } else {
        [1, 0]
    };
    for (o, &t) in perm.iter().enumerate() {
        let s = &states[t];
        let x = DMatrix::from_fn(s.len(), 2, |i, j| if j == 0 { 1.0 } else { s[i] });
        let inv = (x.transpose() * &x).try_inverse().unwrap();
        let (w, var) = (&fitted[o].0, fitted[o].1);
        for k in 0..2 {
            let tol = 5.0 * TRUE_SD[t] * inv[(k, k)].sqrt();
            let err = (w[k] - TRUE_W[t][k]).abs();
            eprintln!(
                "option {o} (true {t}) w[{k}] = {:.4}: error {err:.2e}, tolerance {tol:.2e}",
                w[k]
            );
            assert!(
                err <= tol,
                "option {o} (true {t}): w[{k}] = {} vs {}; error {err:.3e} > {tol:.3e}",
                w[k],
                TRUE_W[t][k]
            );
        }
        let v = TRUE_SD[t] * TRUE_SD[t];
        let n = s.len() as f64;
        let tol = 5.0 * v * (2.0 / n).sqrt() + 2.0 / n * v;
        eprintln!(
            "option {o} (true {t}) σ² = {var:.5}: error {:.2e}, tolerance {tol:.2e}",
            (var - v).abs()
        );
        assert!((var - v).abs() <= tol, "option {o}: σ² = {var} vs {v}");
    }
}

#[test]
fn em_recovers_both_linear_gaussian_sub_policies_and_never_lowers_the_likelihood() {
    let registry = registry();
    let (truth, data, states) = data_and_latent_states(&registry);
    // Maximum likelihood proper: no L2 and no ridge, so the M-step maximises exactly the
    // expected complete-data log-likelihood (each fit warm-started: IRLS with a line search,
    // closed-form least squares) and EM cannot lower the log-likelihood.
    let spec = fit_spec(0.0, 0.0, 100);
    let mut model = OptionModel::for_data(&spec, &registry, &data).unwrap();
    initialize(&mut model, Some(&data), &spec.init, spec.seed).unwrap();
    let outcome = run_em(&mut model, &data, None, &spec.em, &mut Silent).unwrap();

    let history: Vec<f64> = outcome.history.iter().map(|r| r.log_likelihood).collect();
    eprintln!("log-likelihood: {history:?}");
    assert!(history.len() > 3, "{history:?}");
    assert_never_decreases(&history, "log-likelihood");
    let true_ll = log_likelihood(&truth, &data);
    assert!(
        outcome.log_likelihood() >= true_ll,
        "EM's optimum {} is below the generating parameters' {true_ll}",
        outcome.log_likelihood()
    );
    assert_sub_policies_recovered(&model, &states);

    // The fitted model saved as JSON text and loaded back gives bit-identical tables.
    let text = model.to_json_string();
    let saved = OptionModel::parse_spec(&text, "saved model").unwrap();
    let loaded = OptionModel::build(&saved, &registry, None, None).unwrap();
    let (a, b) = (
        PreparedData::new(&model, &data).unwrap(),
        PreparedData::new(&loaded, &data).unwrap(),
    );
    let ta = optinf_framework::em::estep::tables(&model, &a).unwrap();
    let tb = optinf_framework::em::estep::tables(&loaded, &b).unwrap();
    assert_eq!(ta, tb, "tables differ after save and load");
    assert_eq!(
        e_step(&model, &a).unwrap().log_likelihood.to_bits(),
        e_step(&loaded, &b).unwrap().log_likelihood.to_bits()
    );
}

/// Σ over the activation and terminations of (λ/2)‖θ‖²: the log-prior the M-step adds.
fn penalty(model: &OptionModel) -> f64 {
    let l2_of = |spec: Value| spec["l2"].as_f64().unwrap();
    let a = &model.activation().component;
    let mut p = 0.5 * l2_of(a.to_spec()) * a.parameters().iter().map(|v| v * v).sum::<f64>();
    for t in model.terminations() {
        let c = &t.component;
        p += 0.5 * l2_of(c.to_spec()) * c.parameters().iter().map(|v| v * v).sum::<f64>();
    }
    p
}

/// The M-step runs its five fits side by side (`docs/algorithms.md#m-step-targets`): on pools of 1,
/// 2 and 3 threads, five EM iterations give every parameter and every fit report bit for bit the
/// same.
#[test]
fn the_m_step_gives_the_same_bits_on_any_number_of_threads() {
    let registry = registry();
    let (_, data, _) = data_and_latent_states(&registry);
    let spec = fit_spec(0.01, 0.0, 5);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (mut model, prepared) = initialized(&spec, &registry, &data);
            let mut reports = Vec::new();
            for _ in 0..5 {
                let e = e_step(&model, &prepared).unwrap();
                reports.push(m_step(&mut model, &prepared, &e.posteriors, None, &spec.em).unwrap());
            }
            (model.snapshot(), reports)
        })
    };
    let bits = |p: &optinf_framework::model::ModelParameters| -> Vec<u64> {
        p.activation
            .iter()
            .chain(p.terminations.iter().flatten())
            .chain(p.sub_policies.iter().flatten())
            .map(|v| v.to_bits())
            .collect()
    };
    let (one, one_reports) = run(1);
    for threads in [2, 3] {
        let (many, many_reports) = run(threads);
        assert_eq!(
            bits(&one),
            bits(&many),
            "{threads} threads: parameters differ"
        );
        assert_eq!(
            one_reports, many_reports,
            "{threads} threads: reports differ"
        );
    }
}

#[test]
fn with_the_default_l2_em_never_lowers_the_penalised_likelihood() {
    let registry = registry();
    let (_, data, states) = data_and_latent_states(&registry);
    // Default λ = 0.01 (and no ridge, whose prior couples W and Σ): the M-step maximises
    // Q + log-prior, so L − Σ (λ/2)‖θ‖² never decreases, while L alone may dip by the penalty's
    // change once the fit has converged.
    let spec = fit_spec(0.01, 0.0, 100);
    let (mut model, prepared) = initialized(&spec, &registry, &data);
    let mut objective = Vec::new();
    for _ in 0..100 {
        let e = e_step(&model, &prepared).unwrap();
        objective.push(e.log_likelihood - penalty(&model));
        m_step(&mut model, &prepared, &e.posteriors, None, &spec.em).unwrap();
    }
    for pair in objective.windows(2) {
        assert!(
            pair[1] >= pair[0] - 1e-12 * pair[0].abs(),
            "penalised log-likelihood decreased from {} to {}",
            pair[0],
            pair[1]
        );
    }
    assert_sub_policies_recovered(&model, &states);
}

/// The stopping rule made for EM (`docs/algorithms.md#em-newton-stop`): with the default gain
/// tolerance, a loose one and a very loose one, every M-step is still a generalised EM step — the
/// penalised log-likelihood never decreases — and EM reaches the exact M-step's log-likelihood
/// (within 1e-6 relative at the default) with fewer Newton steps.
#[test]
fn em_with_the_gain_rule_never_lowers_the_penalised_likelihood_and_reaches_the_same_optimum() {
    let registry = registry();
    let (_, data, _) = data_and_latent_states(&registry);
    let run = |gain_tolerance: f64| {
        let spec = fit_spec_with_gain_tolerance(0.01, 0.0, 60, gain_tolerance);
        let (mut model, prepared) = initialized(&spec, &registry, &data);
        let (mut objective, mut steps) = (Vec::new(), 0);
        for _ in 0..60 {
            let e = e_step(&model, &prepared).unwrap();
            objective.push(e.log_likelihood - penalty(&model));
            let r = m_step(&mut model, &prepared, &e.posteriors, None, &spec.em).unwrap();
            steps += r.activation.iterations
                + r.terminations.iter().map(|t| t.iterations).sum::<usize>();
        }
        (objective, steps)
    };
    let (exact, exact_steps) = run(0.0);
    for gain_tolerance in [1e-3, 0.1, 0.5] {
        let (objective, steps) = run(gain_tolerance);
        assert_never_decreases(
            &objective,
            &format!("gain tolerance {gain_tolerance}: penalised log-likelihood"),
        );
        assert!(
            steps < exact_steps,
            "gain tolerance {gain_tolerance}: {steps} Newton steps, exact {exact_steps}"
        );
        let (last, reference) = (*objective.last().unwrap(), *exact.last().unwrap());
        if gain_tolerance == 1e-3 {
            assert!(
                (last - reference).abs() <= 1e-6 * reference.abs(),
                "default gain tolerance: {last} against the exact M-step's {reference}"
            );
        }
    }
}

/// Each value of `history` is at least the one before, up to rounding (1e-12 relative).
fn assert_never_decreases(history: &[f64], what: &str) {
    for pair in history.windows(2) {
        assert!(
            pair[1] >= pair[0] - 1e-12 * pair[0].abs(),
            "{what} decreased from {} to {} (history {history:?})",
            pair[0],
            pair[1]
        );
    }
}
