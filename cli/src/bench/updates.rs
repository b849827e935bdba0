//! The RL updates: `lspi_fit/{n}` (tabular LSPI on grid transitions), `reps_update/1000` (one
//! episodic REPS update) and `hireps_update/1000` (one HiREPS update with three options), each
//! with the peer scripts' settings.

use nalgebra::DMatrix;
use optinf_framework::SubPolicy;
use optinf_framework::component::SampleWeights;
use optinf_framework::data::{Action, Actions, Dataset, Trajectory};
use optinf_framework::error::{Error, Result};
use optinf_framework::rand_distr::{Distribution, StandardNormal};
use optinf_framework::registry::Registry;
use optinf_framework::rng::seeded;
use optinf_rl::dual::{DualOptions, HiRepsProblem, RepsProblem};
use optinf_rl::lspi::{LspiSettings, lspi_tabular};
use optinf_rl::transitions::Transitions;
use rand::{Rng, RngExt};
use serde_json::json;

use super::grid::grid10;
use super::{BenchOptions, Figure, Sink, measure};

/// The LSPI figures, then the REPS and the HiREPS update.
pub(super) fn figures(registry: &Registry, opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    lspi(registry, opts, sink)?;
    if opts.wants("reps_update") {
        sink.push(reps_update(registry, opts)?);
    }
    if opts.wants("hireps_update") {
        sink.push(hireps_update(registry, opts)?);
    }
    Ok(())
}

/// N transitions on the 10×10 0.8-success grid from a uniform-random policy with uniform starts
/// over the cells (so every pair is covered), as the peer script collects them.
fn lspi_data(registry: &Registry, n: usize) -> Result<Transitions> {
    let mut env = grid10(registry, 100)?;
    let mut rng = seeded(9, 0);
    let mut trajectories = Vec::new();
    let mut total = 0;
    while total < n {
        let len = 100.min(n - total);
        let mut state = env.reset(&mut rng)?;
        // A uniform start: random moves before recording.
        for _ in 0..rng.random_range(0..30) {
            let s = env.step(&Action::Discrete(rng.random_range(0..4)), &mut rng)?;
            if s.terminated || s.truncated {
                state = env.reset(&mut rng)?;
            } else {
                state = s.observation;
            }
        }
        let mut states = Vec::new();
        let mut actions = Vec::new();
        let mut rewards = Vec::new();
        let mut terminated = false;
        for _ in 0..len {
            let a = rng.random_range(0..4);
            let s = env.step(&Action::Discrete(a), &mut rng)?;
            states.push(std::mem::replace(&mut state, s.observation));
            actions.push(a);
            rewards.push(s.reward);
            if s.terminated || s.truncated {
                terminated = s.terminated;
                break;
            }
        }
        total += states.len();
        trajectories.push(
            Trajectory::from_rows(&states, Actions::Discrete(actions))?
                .with_rewards(rewards)?
                .with_final_state(state, terminated),
        );
    }
    let data = Dataset::new(env.observation_space(), env.action_space(), trajectories)?;
    Transitions::from_dataset(&data, "bench")
}

/// `lspi_fit/{10000,50000}`: tabular LSPI to convergence on grid transitions.
fn lspi(registry: &Registry, opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    for n in [10_000usize, 50_000] {
        let name = format!("lspi_fit/{n}");
        if !opts.wants(&name) {
            continue;
        }
        let tr = lspi_data(registry, n)?;
        // mushroom-rl's stopping rule (‖Δw‖ < 1e-2) and γ, for a like-for-like comparison.
        let settings = LspiSettings {
            gamma: 0.95,
            epsilon: 1e-2,
            ..LspiSettings::default()
        };
        let mut iterations = 0;
        let mut f = measure(&name, if opts.quick { 3 } else { 11 }, || {
            let r = lspi_tabular(&tr, 100, 4, &settings, "bench")?;
            iterations = r.iterations;
            Ok(r.w[0])
        })?;
        f.work = Some((n as f64, "transitions"));
        f.extra.insert("lspi_iterations".into(), json!(iterations));
        sink.push(f);
    }
    Ok(())
}

/// A standard normal draw.
fn normal(rng: &mut dyn Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// One REPS update on 1000 samples of a 10-dimensional parameter (the peer's episodic setting):
/// the dual (η only, ε = 0.05) and the weighted ML fit of a full-covariance Gaussian.
fn reps_update(registry: &Registry, opts: &BenchOptions) -> Result<Figure> {
    let (n, d) = (1000usize, 10usize);
    let mut rng = seeded(2, 0);
    let theta = DMatrix::from_fn(n, d, |_, _| normal(&mut rng));
    let returns: Vec<f64> = (0..n)
        .map(|i| {
            -100.0 * (0..d).map(|j| (theta[(i, j)] - 0.5).powi(2)).sum::<f64>() / d as f64
                + normal(&mut rng)
        })
        .collect();
    let no_features = DMatrix::zeros(n, 0);
    let ones = DMatrix::from_element(n, 1, 1.0);
    let ctx = optinf_framework::conformance::component_context(
        optinf_framework::Space::boxed(vec![1.0], vec![1.0]),
        1,
        optinf_framework::Space::unbounded(d),
    );
    let mut policy = registry.build_sub_policy("linear_gaussian", &json!({}), &ctx)?;
    let actions = Actions::Continuous(theta.clone());
    let mut f = measure("reps_update/1000", if opts.quick { 5 } else { 51 }, || {
        let problem = RepsProblem {
            rewards: &returns,
            dphi: &no_features,
            epsilon: 0.05,
            lambda_v: 0.0,
        };
        let sol = problem
            .solve(&DualOptions::default())
            .map_err(|e| Error::numerical("bench reps", e))?;
        let w: Vec<f64> = sol.log_weights.iter().map(|l| l.exp()).collect();
        policy.fit(&ones, &actions, SampleWeights::new(&w))?;
        Ok(sol.eta)
    })?;
    f.work = Some((n as f64, "samples"));
    Ok(f)
}

/// One HiREPS update on 1000 samples with 3 options and 5 value features: the dual (η, ξ, v) and
/// the weighted ML fits of the three linear-Gaussian options.
fn hireps_update(registry: &Registry, opts: &BenchOptions) -> Result<Figure> {
    let (n, k, m) = (1000usize, 3usize, 5usize);
    let mut rng = seeded(4, 0);
    let rewards: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
    let dphi = DMatrix::from_fn(n, m, |_, _| normal(&mut rng));
    let resp = DMatrix::from_fn(n, k, |_, _| rng.random::<f64>() + 0.05);
    let log_resp = DMatrix::from_fn(n, k, |i, o| (resp[(i, o)] / resp.row(i).sum()).ln());
    let states = DMatrix::from_fn(n, 4, |_, j| if j == 3 { 1.0 } else { normal(&mut rng) });
    let actions = Actions::Continuous(DMatrix::from_fn(n, 1, |_, _| normal(&mut rng)));
    let ctx = optinf_framework::conformance::component_context(
        optinf_framework::Space::unbounded(4),
        k,
        optinf_framework::Space::unbounded(1),
    );
    let mut policies: Vec<Box<dyn SubPolicy>> = (0..k)
        .map(|_| registry.build_sub_policy("linear_gaussian", &json!({}), &ctx))
        .collect::<Result<_>>()?;
    let mut f = measure(
        "hireps_update/1000",
        if opts.quick { 5 } else { 31 },
        || {
            let problem = HiRepsProblem {
                rewards: &rewards,
                dphi: &dphi,
                log_resp: &log_resp,
                epsilon: 0.5,
                kappa: 0.8 * 1.0,
                lambda_v: 1e-6,
            };
            let sol = problem
                .solve(&DualOptions::default())
                .map_err(|e| Error::numerical("bench hireps", e))?;
            for (o, p) in policies.iter_mut().enumerate() {
                let w: Vec<f64> = (0..n).map(|i| sol.normalized[(i, o)]).collect();
                p.fit(&states, &actions, SampleWeights::with_mass(&w, n as f64))?;
            }
            Ok(sol.eta)
        },
    )?;
    f.work = Some((n as f64, "samples"));
    Ok(f)
}
