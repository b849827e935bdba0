//! Helpers shared by the optinf-rl integration tests: a registry with the built-in components and
//! weighters, tabular option models, and data from small chain MDPs.
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::DMatrix;
use optinf_framework::data::{Actions, Dataset, Trajectory};
use optinf_framework::registry::{Registry, WeighterContext};
use optinf_framework::rng::seeded;
use optinf_framework::weighter::Weighter;
use optinf_framework::{OptionModel, Space};
use rand::RngExt;
use serde_json::{Value, json};

/// The built-in components and this crate's weighters.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    optinf_rl::register(&mut r).unwrap();
    r
}

/// A tabular option model over `Discrete(states)` × `Discrete(actions)` with a `onehot` feature
/// node, K = `sub_policies.len()` options with the given categorical sub-policies.
pub fn tabular_model(states: usize, actions: usize, sub_policies: &[Vec<f64>]) -> OptionModel {
    let spec = json!({
        "options": sub_policies.len(),
        "features": {"onehot": {"type": "tabular"}},
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular", "init_prob": 0.3},
        "sub_policy": sub_policies.iter().map(|p| json!({"type": "categorical", "probs": p})).collect::<Vec<_>>(),
        "init": {"type": "none"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "test spec").unwrap();
    OptionModel::build(
        &spec,
        &registry(),
        Some(&Space::discrete(states)),
        Some(&Space::discrete(actions)),
    )
    .unwrap()
}

/// A weighter context for discrete spaces.
pub fn context(states: usize, actions: usize, options: usize) -> WeighterContext {
    WeighterContext {
        place: "weighter".into(),
        options,
        observation_space: Space::discrete(states),
        action_space: Space::discrete(actions),
    }
}

/// Builds a registered weighter.
pub fn weighter(kind: &str, params: Value, ctx: &WeighterContext) -> Box<dyn Weighter> {
    registry().build_weighter(kind, &params, ctx).unwrap()
}

/// A chain MDP: states 0..n, the last one a terminal goal. Action 1 moves right, action 0 left,
/// any other action stays; the move succeeds with probability `p`, otherwise the agent slips the
/// other way (walls clamp). Reward −1 per step, +10 for entering the goal.
#[derive(Debug, Clone, Copy)]
pub struct Chain {
    pub n: usize,
    pub actions: usize,
    pub p: f64,
}

impl Chain {
    pub fn goal(&self) -> usize {
        self.n - 1
    }

    fn shift(&self, s: usize, dir: i64) -> usize {
        (s as i64 + dir).clamp(0, self.n as i64 - 1) as usize
    }

    /// The outcomes of (s, a): (probability, next state).
    pub fn outcomes(&self, s: usize, a: usize) -> Vec<(f64, usize)> {
        let dir = match a {
            0 => -1,
            1 => 1,
            _ => 0,
        };
        if dir == 0 || self.p == 1.0 {
            vec![(1.0, self.shift(s, dir))]
        } else {
            vec![
                (self.p, self.shift(s, dir)),
                (1.0 - self.p, self.shift(s, -dir)),
            ]
        }
    }

    pub fn reward(&self, s2: usize) -> f64 {
        if s2 == self.goal() { 10.0 } else { -1.0 }
    }

    /// Exact Q^π of a deterministic policy: solves (I − γ P_π) Q = R over the pairs.
    pub fn q_of_policy(&self, policy: &[usize], gamma: f64) -> DMatrix<f64> {
        let k = self.n * self.actions;
        let mut m = DMatrix::<f64>::identity(k, k);
        let mut b = nalgebra::DVector::zeros(k);
        for s in 0..self.n - 1 {
            for a in 0..self.actions {
                let x = s * self.actions + a;
                for (p, s2) in self.outcomes(s, a) {
                    b[x] += p * self.reward(s2);
                    if s2 != self.goal() {
                        m[(x, s2 * self.actions + policy[s2])] -= gamma * p;
                    }
                }
            }
        }
        let q = m.lu().solve(&b).unwrap();
        DMatrix::from_fn(self.n, self.actions, |s, a| q[s * self.actions + a])
    }

    /// Q* by value iteration to 1e-13.
    pub fn q_star(&self, gamma: f64) -> DMatrix<f64> {
        let mut q = DMatrix::<f64>::zeros(self.n, self.actions);
        loop {
            let mut next = DMatrix::<f64>::zeros(self.n, self.actions);
            for s in 0..self.n - 1 {
                for a in 0..self.actions {
                    next[(s, a)] = self
                        .outcomes(s, a)
                        .iter()
                        .map(|(p, s2)| {
                            let v = if *s2 == self.goal() {
                                0.0
                            } else {
                                q.row(*s2).max()
                            };
                            p * (self.reward(*s2) + gamma * v)
                        })
                        .sum();
                }
            }
            let diff = (&next - &q).amax();
            q = next;
            if diff < 1e-13 {
                return q;
            }
        }
    }

    /// Every non-terminal (s, a) sampled `per_pair` times, with the outcomes in exact proportion
    /// (`per_pair · p` must be whole), each sample a one-step trajectory with its final state.
    pub fn exact_samples(&self, per_pair: usize) -> Dataset {
        let mut trajs = Vec::new();
        for s in 0..self.n - 1 {
            for a in 0..self.actions {
                for (p, s2) in self.outcomes(s, a) {
                    let count = (p * per_pair as f64).round() as usize;
                    for _ in 0..count {
                        trajs.push(
                            Trajectory::from_rows(&[vec![s as f64]], Actions::Discrete(vec![a]))
                                .unwrap()
                                .with_rewards(vec![self.reward(s2)])
                                .unwrap()
                                .with_final_state(vec![s2 as f64], s2 == self.goal()),
                        );
                    }
                }
            }
        }
        Dataset::new(
            Space::discrete(self.n),
            Space::discrete(self.actions),
            trajs,
        )
        .unwrap()
    }

    /// `episodes` uniformly random walks of at most `horizon` steps from state 0, seeded.
    pub fn random_walks(&self, episodes: usize, horizon: usize, seed: u64) -> Dataset {
        let mut trajs = Vec::new();
        for e in 0..episodes {
            let mut rng = seeded(seed, e as u64);
            let mut s = 0usize;
            let (mut states, mut actions, mut rewards) = (vec![], vec![], vec![]);
            let mut done = false;
            for _ in 0..horizon {
                let a = rng.random_range(0..self.actions);
                let u: f64 = rng.random();
                let mut acc = 0.0;
                let mut s2 = s;
                for (p, n) in self.outcomes(s, a) {
                    acc += p;
                    s2 = n;
                    if u < acc {
                        break;
                    }
                }
                states.push(vec![s as f64]);
                actions.push(a);
                rewards.push(self.reward(s2));
                s = s2;
                if s == self.goal() {
                    done = true;
                    break;
                }
            }
            trajs.push(
                Trajectory::from_rows(&states, Actions::Discrete(actions))
                    .unwrap()
                    .with_rewards(rewards)
                    .unwrap()
                    .with_final_state(vec![s as f64], done),
            );
        }
        Dataset::new(
            Space::discrete(self.n),
            Space::discrete(self.actions),
            trajs,
        )
        .unwrap()
    }
}

/// `data` with uniform noise in ±`scale` added to every reward (seeded), so that no value
/// function explains the rewards exactly and the REPS KL bound binds.
pub fn with_reward_noise(data: &Dataset, scale: f64, seed: u64) -> Dataset {
    let mut rng = seeded(seed, 99);
    let trajs = data
        .trajectories()
        .iter()
        .map(|t| {
            let r: Vec<f64> = t
                .rewards()
                .unwrap()
                .iter()
                .map(|r| r + rng.random_range(-scale..scale))
                .collect();
            let mut n = Trajectory::new(t.states().clone(), t.actions().clone())
                .unwrap()
                .with_rewards(r)
                .unwrap();
            if let Some(f) = t.final_state() {
                n = n.with_final_state(f.to_vec(), t.terminated());
            }
            n
        })
        .collect();
    Dataset::new(
        data.observation_space().clone(),
        data.action_space().clone(),
        trajs,
    )
    .unwrap()
}
