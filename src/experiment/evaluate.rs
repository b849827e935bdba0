//! Evaluation of a fitted model: rollouts of the hierarchical policy in the environment, scored
//! by the experiment's success criterion.

use optinf_framework::OptionModel;
use optinf_framework::data::Trajectory;
use optinf_framework::error::Result;
use optinf_framework::policy::ActionMode;
use optinf_framework::rng::seeded;
use optinf_rl::rl_loop::EnvFactory;
use rayon::prelude::*;
use serde::Serialize;

use super::spec::Success;

/// Stream base of evaluation rollouts (distinct from the demonstrations' streams).
pub const EVALUATION_BASE: u64 = 2 << 32;
/// Stream base of mean-action evaluation rollouts.
pub const MEAN_EVALUATION_BASE: u64 = 3 << 32;

/// Evaluation rollouts run side by side in blocks of this many.
const EVALUATION_BLOCK: usize = 64;

/// Whether one episode succeeded.
pub fn succeeded(success: &Success, trajectory: &Trajectory) -> bool {
    match success {
        Success::PendulumUpright {
            threshold,
            last_steps,
        } => {
            let states = trajectory.states();
            let t = trajectory.len();
            if t < *last_steps || states.ncols() != 3 {
                return false;
            }
            (t - last_steps..t).all(|i| {
                let theta = states[(i, 0)].atan2(states[(i, 1)]);
                theta.abs() < *threshold
            })
        }
        Success::Terminated => trajectory.terminated(),
    }
}

/// What the rollouts of one model showed.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct Evaluation {
    /// Rollouts per mode.
    pub rollouts: usize,
    /// Fraction of successful rollouts of the stochastic policy (actions sampled).
    pub success_rate: Option<f64>,
    /// Fraction of successful rollouts with the sub-policies' mean actions.
    pub success_rate_mean_action: Option<f64>,
    /// Average reward per step over the stochastic rollouts.
    pub average_reward: f64,
    /// Average return (sum of rewards) over the stochastic rollouts.
    pub average_return: f64,
    /// Mean length of the stochastic rollouts (the steps to goal of an episodic task; the
    /// episode length when the goal was not reached).
    pub steps_to_goal: f64,
    /// Fraction of stochastic rollouts that ended in a terminal state.
    pub terminated: f64,
    /// Fraction of rollout steps spent in each option.
    pub option_usage: Vec<f64>,
    /// Average number of steps an option stays active once activated.
    pub mean_duration: f64,
}

/// Runs `n` rollouts with each action mode from stream bases derived from `seed`; returns the
/// evaluation and the first `keep` stochastic rollouts.
pub fn evaluate(
    model: &OptionModel,
    make_env: &EnvFactory<'_>,
    n: usize,
    success: Option<&Success>,
    seed: u64,
    keep: usize,
) -> Result<(Evaluation, Vec<Trajectory>)> {
    let k = model.options();
    let mut usage = vec![0.0; k];
    let (mut wins, mut wins_mean) = (0usize, 0usize);
    let (mut reward_per_step, mut total_return) = (0.0, 0.0);
    let (mut steps, mut activations, mut ended) = (0usize, 0usize, 0usize);
    let mut kept = Vec::new();
    // Rollout i depends on its own streams alone (and a fresh environment, reset from them, as in
    // the RL loop's episodes), so the rollouts of a block run side by side on the thread pool;
    // their statistics are then summed in rollout order, which keeps every bit independent of the
    // number of threads. Blocks bound the rollouts held in memory at once.
    for block in (0..n).step_by(EVALUATION_BLOCK) {
        let outcomes: Vec<Result<(Trajectory, bool)>> = (block..(block + EVALUATION_BLOCK).min(n))
            .into_par_iter()
            .map(|i| {
                // A stop request ends the evaluation between rollouts (the job is then re-run on
                // resume).
                optinf_framework::interrupt::check(|| format!("evaluation rollout {i} of {n}"))?;
                let mut env = make_env()?;
                let mut rng = seeded(seed, EVALUATION_BASE + i as u64);
                let t = model.rollout(env.as_mut(), ActionMode::Sample, None, &mut rng)?;
                let win_mean = match success {
                    Some(s) => {
                        let mut rng = seeded(seed, MEAN_EVALUATION_BASE + i as u64);
                        let t = model.rollout(env.as_mut(), ActionMode::Mean, None, &mut rng)?;
                        succeeded(s, &t)
                    }
                    None => false,
                };
                Ok((t, win_mean))
            })
            .collect();
        for outcome in outcomes {
            let (t, win_mean) = outcome?;
            if let Some(s) = success {
                wins += usize::from(succeeded(s, &t));
            }
            wins_mean += usize::from(win_mean);
            reward_per_step += t.total_reward() / t.len() as f64;
            total_return += t.total_reward();
            if let Some(l) = t.latent() {
                for o in &l.options {
                    usage[*o] += 1.0;
                }
                // A termination that re-selects the same option does not end its activation.
                activations += 1 + l.options.windows(2).filter(|w| w[0] != w[1]).count();
            }
            steps += t.len();
            ended += usize::from(t.terminated());
            if kept.len() < keep {
                kept.push(t);
            }
        }
    }
    let nf = n.max(1) as f64;
    Ok((
        Evaluation {
            rollouts: n,
            success_rate: success.map(|_| wins as f64 / nf),
            success_rate_mean_action: success.map(|_| wins_mean as f64 / nf),
            average_reward: reward_per_step / nf,
            average_return: total_return / nf,
            steps_to_goal: steps as f64 / nf,
            terminated: ended as f64 / nf,
            option_usage: usage.iter().map(|u| u / steps.max(1) as f64).collect(),
            mean_duration: steps as f64 / activations.max(1) as f64,
        },
        kept,
    ))
}

/// Kept rollouts as a data set over the spaces of `like` (`None` when there are none).
pub fn rollout_set(
    like: &optinf_framework::Dataset,
    rollouts: Vec<Trajectory>,
) -> Result<Option<optinf_framework::Dataset>> {
    rollouts_over(like.observation_space(), like.action_space(), rollouts)
}

/// Kept rollouts as a data set over the given spaces (`None` when there are none).
pub fn rollouts_over(
    observation_space: &optinf_framework::Space,
    action_space: &optinf_framework::Space,
    rollouts: Vec<Trajectory>,
) -> Result<Option<optinf_framework::Dataset>> {
    if rollouts.is_empty() {
        return Ok(None);
    }
    Ok(Some(optinf_framework::Dataset::new(
        observation_space.clone(),
        action_space.clone(),
        rollouts,
    )?))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use serde_json::json;

    /// More rollouts than one block, on pools of 1, 2 and 3 threads: the same statistics, bit for
    /// bit, and the same kept rollouts.
    #[test]
    fn the_evaluation_does_not_depend_on_the_threads() {
        let registry = crate::registry().unwrap();
        let env_spec = json!({"type": "two_rooms"});
        let make_env = || super::super::imitation::build_environment(&registry, &env_spec);
        let probe = make_env().unwrap();
        let spec = OptionModel::parse_spec(
            &json!({
                "options": 4,
                "activation": {"type": "tabular"},
                "termination": {"type": "tabular", "init_prob": 0.5},
                "sub_policy": {"type": "categorical"},
                "init": {"type": "perturb", "scale": 0.5}
            })
            .to_string(),
            "model",
        )
        .unwrap();
        let mut model = OptionModel::build(
            &spec,
            &registry,
            Some(&probe.observation_space()),
            Some(&probe.action_space()),
        )
        .unwrap();
        optinf_framework::em::initialize(&mut model, None, &spec.init, 5).unwrap();
        let n = EVALUATION_BLOCK * 2 + 3;
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| evaluate(&model, &make_env, n, Some(&Success::Terminated), 9, 3))
                .unwrap()
        };
        let (one, kept_one) = run(1);
        assert_eq!(one.rollouts, n);
        assert_eq!(kept_one.len(), 3);
        let bits = |e: &Evaluation| {
            let mut v = vec![
                e.success_rate.unwrap().to_bits(),
                e.success_rate_mean_action.unwrap().to_bits(),
                e.average_reward.to_bits(),
                e.average_return.to_bits(),
                e.steps_to_goal.to_bits(),
                e.terminated.to_bits(),
                e.mean_duration.to_bits(),
            ];
            v.extend(e.option_usage.iter().map(|u| u.to_bits()));
            v
        };
        for threads in [2, 3] {
            let (many, kept_many) = run(threads);
            assert_eq!(bits(&one), bits(&many), "{threads} threads");
            assert_eq!(kept_one, kept_many, "{threads} threads: kept rollouts");
        }
    }
}
