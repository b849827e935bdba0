//! The EM iteration and the softmax fit of the pendulum imitation model with three options:
//!
//! * `em_iteration/pendulum/{5,50}`: one E-step and one M-step from the k-means initialisation,
//!   over 5 and 50 demonstrations of 100 steps (the plugin overhead figures time the same
//!   iteration); `newton_steps` counts the Newton steps of the M-step's fits and
//!   `activation_newton_steps` those of the activation; they stop by the rule made for EM
//!   (`gain_tolerance` 1e-3 on the activation and terminations);
//! * `softmax_fit/pendulum/{5,50}`: the activation's fit alone in that first M-step (weighted soft
//!   targets on the squared-expansion features), the peer of scikit-learn's `LogisticRegression`.
//!
//! With the environment variable `OPTINF_BENCH_EXPORT` set to a folder, these figures also write
//! `pendulum_<episodes>.json` there: the features, actions and trajectory lengths, the initial
//! parameters, the first two log-likelihoods and the activation fit's data and result, so that the
//! peer scripts (`scripts/peers/`) compute the same numbers on the same data.

use std::path::PathBuf;

use nalgebra::DMatrix;
use optinf_framework::component::SampleWeights;
use optinf_framework::data::{Actions, Dataset};
use optinf_framework::em::{EStep, PreparedData, e_step, initialize, m_step};
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::Registry;
use optinf_framework::spec::EmSpec;
use optinf_framework::{ModelSpec, OptionModel};
use serde_json::{Value, json};

use super::{BenchOptions, Figure, Sink, measure};

/// The stopping rule made for EM that these figures time (`docs/algorithms.md#em-newton-stop`;
/// opt-in in specs for now).
const GAIN_TOLERANCE: f64 = 1e-3;

/// The episode counts of the pendulum figures.
const EPISODES: [usize; 2] = [5, 50];

/// `em_iteration/pendulum/{5,50}` and `softmax_fit/pendulum/{5,50}`.
pub(super) fn figures(registry: &Registry, opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    for episodes in EPISODES {
        let reps = match (opts.quick, episodes) {
            (true, 5) => 5,
            (true, _) => 3,
            (false, 5) => 51,
            (false, _) => 21,
        };
        let name = format!("em_iteration/pendulum/{episodes}");
        if opts.wants(&name) {
            // Inside the thread pool, as an experiment's jobs run (`Experiment::run`): the
            // iteration's parallel steps are shared by work stealing, not handed over from this
            // thread and back.
            let mut f =
                rayon::scope(|_| em_iteration(registry, &name, "linear_gaussian", episodes, reps))?;
            f.extra.insert("options".into(), json!(3));
            sink.push(f);
        }
        let name = format!("softmax_fit/pendulum/{episodes}");
        if opts.wants(&name) {
            sink.push(softmax_fit(registry, &name, episodes, reps)?);
        }
    }
    Ok(())
}

/// The pendulum imitation model (softmax activation and logistic termination on squared
/// features, the given sub-policy on the state with a bias) over `episodes` demonstrations,
/// initialised by k-means.
pub(super) fn pendulum_model(
    registry: &Registry,
    options: usize,
    sub_policy: &str,
    episodes: usize,
) -> Result<(OptionModel, Dataset)> {
    let spec = json!({
        "options": options,
        "features": {
            "quad": {"type": "polynomial", "input": "state", "degree": 2},
            "lin": {"type": "bias", "input": "state"}
        },
        "activation": {"type": "softmax", "features": "quad", "gain_tolerance": GAIN_TOLERANCE},
        "termination": {"type": "logistic", "features": "quad", "init_prob": 0.5,
                        "gain_tolerance": GAIN_TOLERANCE},
        "sub_policy": {"type": sub_policy, "features": "lin"},
        "init": {"type": "kmeans"}
    });
    let spec: ModelSpec =
        serde_json::from_value(spec).map_err(|e| Error::input("bench", e.to_string()))?;
    let mut env = optinf_envs::Pendulum::new(optinf_envs::PendulumSettings::default())?;
    let mut demo = optinf_envs::demonstrator_for(&env, &Value::Null)?;
    let data = optinf_envs::record(&mut env, demo.as_mut(), episodes, 0)?;
    let mut model = OptionModel::for_data(&spec, registry, &data)?;
    initialize(&mut model, Some(&data), &spec.init, 0)?;
    Ok((model, data))
}

/// One EM iteration (E-step and M-step) of the pendulum imitation model.
pub(super) fn em_iteration(
    registry: &Registry,
    name: &str,
    sub_policy: &str,
    episodes: usize,
    reps: usize,
) -> Result<Figure> {
    let (mut model, data) = pendulum_model(registry, 3, sub_policy, episodes)?;
    let prepared = PreparedData::new(&model, &data)?;
    let em = EmSpec::default();
    let snapshot = model.snapshot();
    let (mut newton_steps, mut activation_steps) = (0, 0);
    let mut f = measure(name, reps, || {
        model.restore(&snapshot)?;
        let e = e_step(&model, &prepared)?;
        let report = m_step(&mut model, &prepared, &e.posteriors, None, &em)?;
        activation_steps = report.activation.iterations;
        newton_steps = report.activation.iterations
            + report
                .terminations
                .iter()
                .map(|r| r.iterations)
                .sum::<usize>()
            + report
                .sub_policies
                .iter()
                .map(|r| r.iterations)
                .sum::<usize>();
        Ok(e.log_likelihood)
    })?;
    f.work = Some((data.total_steps() as f64, "steps"));
    f.extra.insert("newton_steps".into(), json!(newton_steps));
    f.extra
        .insert("activation_newton_steps".into(), json!(activation_steps));
    Ok(f)
}

/// The activation fit's data in the first M-step: per row the weight Σ_o γ_t(o, 1) and the
/// targets γ_t(·, 1) / Σ_o γ_t(o, 1) (uniform, with weight 0, where the sum is 0), as
/// `framework/src/em/mstep.rs` forms them; returns (targets, weights, mass).
fn activation_data(e: &EStep, options: usize) -> (DMatrix<f64>, Vec<f64>, f64) {
    let n: usize = e.posteriors.iter().map(|p| p.steps()).sum();
    let mut targets = DMatrix::from_element(n, options, 1.0 / options as f64);
    let mut weights = vec![0.0; n];
    let mut mass = 0.0;
    let mut row = 0;
    for p in &e.posteriors {
        for t in 0..p.steps() {
            let switch = p.switch(t);
            let total: f64 = switch.iter().sum();
            if total > 0.0 {
                for (o, s) in switch.iter().enumerate() {
                    targets[(row, o)] = s / total;
                }
                weights[row] = total;
            }
            mass += total;
            row += 1;
        }
    }
    (targets, weights, mass)
}

/// The activation's fit alone on the data of the first M-step of [`em_iteration`].
fn softmax_fit(registry: &Registry, name: &str, episodes: usize, reps: usize) -> Result<Figure> {
    let (mut model, data) = pendulum_model(registry, 3, "linear_gaussian", episodes)?;
    let prepared = PreparedData::new(&model, &data)?;
    let e = e_step(&model, &prepared)?;
    let (targets, weights, mass) = activation_data(&e, model.options());
    let phi = prepared.features().get(model.activation().node).clone();
    let start = model.activation().component.parameters();
    let mut iterations = 0;
    let mut objective = 0.0;
    let mut f = measure(name, reps, || {
        model.activation_mut().set_parameters(&start)?;
        let report =
            model
                .activation_mut()
                .fit(&phi, &targets, SampleWeights::with_mass(&weights, mass))?;
        iterations = report.iterations;
        objective = report.objective.unwrap_or(f64::NAN);
        Ok(())
    })?;
    f.work = Some((phi.nrows() as f64, "samples"));
    f.extra.insert("newton_steps".into(), json!(iterations));
    f.extra.insert("objective".into(), json!(objective));
    if let Some(dir) = std::env::var_os("OPTINF_BENCH_EXPORT") {
        let fitted = model.activation().component.parameters();
        model.activation_mut().set_parameters(&start)?;
        export(
            PathBuf::from(dir),
            registry,
            episodes,
            &Export {
                targets: &targets,
                weights: &weights,
                mass,
                fitted: &fitted,
                objective,
            },
        )?;
    }
    Ok(f)
}

/// The activation fit's data and result, for [`export`].
struct Export<'a> {
    targets: &'a DMatrix<f64>,
    weights: &'a [f64],
    mass: f64,
    fitted: &'a [f64],
    objective: f64,
}

/// A matrix as a list of rows.
fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// Writes `pendulum_<episodes>.json` into `dir` (see the module docs): the model of
/// [`pendulum_model`], its data, the log-likelihoods before and after one EM iteration, and the
/// activation fit `x`.
fn export(dir: PathBuf, registry: &Registry, episodes: usize, x: &Export<'_>) -> Result<()> {
    let (mut model, data) = pendulum_model(registry, 3, "linear_gaussian", episodes)?;
    let prepared = PreparedData::new(&model, &data)?;
    let features = prepared.features();
    let quad = features.get(model.activation().node);
    let lin = features.get(model.sub_policies()[0].node);
    let actions = match prepared.actions() {
        Actions::Continuous(a) => rows(a),
        Actions::Discrete(_) => return Err(Error::input("bench export", "discrete actions")),
    };
    let lengths: Vec<usize> = (0..prepared.trajectories())
        .map(|i| prepared.span(i).1)
        .collect();
    let initial = json!({
        "activation": model.activation().component.parameters(),
        "terminations": model.terminations().iter().map(|t| t.component.parameters()).collect::<Vec<_>>(),
        "sub_policies": model.sub_policies().iter().map(|s| s.component.parameters()).collect::<Vec<_>>(),
        "sub_policy_specs": model.sub_policies().iter().map(|s| s.component.to_spec()).collect::<Vec<_>>(),
        "termination_specs": model.terminations().iter().map(|t| t.component.to_spec()).collect::<Vec<_>>(),
        "activation_spec": model.activation().component.to_spec(),
    });
    let e0 = e_step(&model, &prepared)?;
    m_step(
        &mut model,
        &prepared,
        &e0.posteriors,
        None,
        &EmSpec::default(),
    )?;
    let e1 = e_step(&model, &prepared)?;
    let out = json!({
        "episodes": episodes,
        "options": model.options(),
        "lengths": lengths,
        "quad": rows(quad),
        "lin": rows(lin),
        "actions": actions,
        "initial": initial,
        "log_likelihood_initial": e0.log_likelihood,
        "log_likelihood_after_one_iteration": e1.log_likelihood,
        "activation_fit": {
            "targets": rows(x.targets),
            "weights": x.weights,
            "mass": x.mass,
            "l2": 0.01,
            "fitted": x.fitted,
            "objective": x.objective,
        },
    });
    std::fs::create_dir_all(&dir).map_err(|e| Error::input("bench export", e.to_string()))?;
    let path = dir.join(format!("pendulum_{episodes}.json"));
    std::fs::write(&path, out.to_string())
        .map_err(|e| Error::input("bench export", format!("{}: {e}", path.display())))
}
