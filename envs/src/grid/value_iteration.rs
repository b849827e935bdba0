//! The known model of a grid world solved exactly, as the yardstick for learned policies
//! (`docs/algorithms.md#value-iteration`).
//!
//! * [`expected_steps_to_goal`]: the stochastic-shortest-path problem "reach the goal in as few
//!   expected steps as possible", E*(s) = 1 + min_a Σ_s' P(s'|s,a) E*(s'), E*(goal) = 0, by value
//!   iteration from 0 (monotone for this problem), then finished by policy iteration with exact
//!   policy evaluation, so the result is the optimum to the precision of a linear solve and the
//!   greedy policy is optimal. The 500-step limit is ignored here: truncation probabilities of an
//!   optimal policy on the shipped maps are far below 1e-12.
//! * [`optimal_returns`]: the optimal expected undiscounted return of the actual finite-horizon
//!   episode (reward rules of [`super::world`]), by backward induction over the T steps. Because
//!   reaching the goal at step t returns T + 1 − 2t, this equals T + 1 − 2 E*(s) up to
//!   truncation — a cross-check of the two computations that the tests run.
//! * [`evaluate_policy`]: the expected steps to goal of any stationary (stochastic) policy, e.g.
//!   a learned one, solved exactly; ∞ where the goal is not reached with probability 1.

use nalgebra::{DMatrix, DVector};
use optinf_framework::error::{Error, Result};

use super::map::GridMap;
use super::world::{GridWorld, transition};

/// The solution of a grid world's known model.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// E*(s): the optimal expected number of steps from cell `s` to the goal. 0 at the goal;
    /// ∞ for obstacles and for cells that cannot reach the goal.
    pub expected_steps: Vec<f64>,
    /// An optimal action per cell; 0 where meaningless.
    pub policy: Vec<usize>,
    /// Value-iteration sweeps before the policy-iteration finish.
    pub iterations: usize,
    /// V*_0(s): the optimal expected undiscounted return of a whole episode started in `s` (the
    /// finite-horizon optimum with the environment's rewards). NaN for obstacles; 0 at the goal.
    pub optimal_return: Vec<f64>,
    /// The start cell.
    pub start: usize,
}

impl Solution {
    /// E* from the start cell.
    pub fn start_expected_steps(&self) -> f64 {
        self.expected_steps[self.start]
    }

    /// V*_0 from the start cell: the best expected return of an episode.
    pub fn start_optimal_return(&self) -> f64 {
        self.optimal_return[self.start]
    }
}

/// Solves `world`'s model (module docs).
pub fn solve(world: &GridWorld) -> Solution {
    let map = world.map();
    let p = world.settings().success_prob;
    let (expected_steps, policy, iterations) = expected_steps_to_goal(map, p);
    Solution {
        expected_steps,
        policy,
        iterations,
        optimal_return: optimal_returns(map, p, world.settings().steps),
        start: map.start(),
    }
}

type Model = Vec<[Vec<(usize, f64)>; 4]>;

fn model(map: &GridMap, success_prob: f64) -> Model {
    (0..map.cells())
        .map(|s| std::array::from_fn(|a| transition(map, success_prob, s, a)))
        .collect()
}

/// The cells where the agent acts: free and not the goal.
fn acting_cells(map: &GridMap) -> impl Iterator<Item = usize> + '_ {
    (0..map.cells()).filter(move |&s| !map.is_blocked(s) && s != map.goal())
}

/// E*(s) and an optimal policy, and the number of value-iteration sweeps (module docs).
pub fn expected_steps_to_goal(map: &GridMap, success_prob: f64) -> (Vec<f64>, Vec<usize>, usize) {
    let model = model(map, success_prob);
    let reachable: Vec<bool> = map
        .distances_to(map.goal())
        .iter()
        .map(Option::is_some)
        .collect();
    let cells: Vec<usize> = acting_cells(map).filter(|&s| reachable[s]).collect();
    let mut v = vec![0.0; map.cells()];
    let q = |v: &[f64], s: usize, a: usize| -> f64 {
        1.0 + model[s][a].iter().map(|&(t, p)| p * v[t]).sum::<f64>()
    };
    // Value iteration (Gauss–Seidel sweeps), from below.
    let mut iterations = 0;
    while !cells.is_empty() {
        iterations += 1;
        let mut change: f64 = 0.0;
        for &s in &cells {
            let best = (0..4).map(|a| q(&v, s, a)).fold(f64::INFINITY, f64::min);
            change = change.max((best - v[s]).abs() / best.max(1.0));
            v[s] = best;
        }
        if change < 1e-10 || iterations >= 100_000 {
            break;
        }
    }
    // Policy iteration to finish: evaluate the policy exactly, switch an action only where
    // another is better by more than rounding, repeat until nothing switches.
    let best_action = |v: &[f64], s: usize| -> usize {
        let qs: [f64; 4] = std::array::from_fn(|a| q(v, s, a));
        let best = qs.iter().copied().fold(f64::INFINITY, f64::min);
        qs.iter().position(|&x| x <= best).unwrap_or(0)
    };
    let mut policy = vec![0; map.cells()];
    for &s in &cells {
        policy[s] = best_action(&v, s);
    }
    for _ in 0..1000 {
        v = evaluate_deterministic(map, &model, &policy);
        let mut switched = false;
        for &s in &cells {
            let b = best_action(&v, s);
            if q(&v, s, policy[s]) > q(&v, s, b) + 1e-12 * v[s].max(1.0) {
                policy[s] = b;
                switched = true;
            }
        }
        if !switched {
            break;
        }
    }
    for s in 0..map.cells() {
        if map.is_blocked(s) || (!reachable[s] && s != map.goal()) {
            v[s] = f64::INFINITY;
        }
    }
    (v, policy, iterations)
}

fn evaluate_deterministic(map: &GridMap, model: &Model, policy: &[usize]) -> Vec<f64> {
    let rows: Vec<[f64; 4]> = policy
        .iter()
        .map(|&a| std::array::from_fn(|b| if a == b { 1.0 } else { 0.0 }))
        .collect();
    evaluate_with_model(map, model, &rows)
}

/// Expected steps to the goal under a stationary policy, `policy[s][a]` = π(a | s), one row per
/// cell (rows of obstacles and of the goal are ignored). ∞ where the goal is not reached with
/// probability 1; 0 at the goal.
pub fn evaluate_policy(map: &GridMap, success_prob: f64, policy: &[[f64; 4]]) -> Result<Vec<f64>> {
    if policy.len() != map.cells() {
        return Err(Error::input(
            "evaluate_policy",
            format!(
                "the policy has {} rows but the map has {} cells",
                policy.len(),
                map.cells()
            ),
        ));
    }
    for s in acting_cells(map) {
        let row = &policy[s];
        let sum: f64 = row.iter().sum();
        if row.iter().any(|p| !p.is_finite() || *p < 0.0) || (sum - 1.0).abs() > 1e-9 {
            return Err(Error::input(
                "evaluate_policy",
                format!("row {s} is {row:?}; each row must be probabilities summing to 1"),
            ));
        }
    }
    Ok(evaluate_with_model(map, &model(map, success_prob), policy))
}

fn evaluate_with_model(map: &GridMap, model: &Model, policy: &[[f64; 4]]) -> Vec<f64> {
    let n = map.cells();
    let goal = map.goal();
    // P_π restricted to positive entries.
    let mut succ: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for s in acting_cells(map) {
        for (a, &pa) in policy[s].iter().enumerate() {
            if pa > 0.0 {
                for &(t, p) in &model[s][a] {
                    match succ[s].iter_mut().find(|(x, _)| *x == t) {
                        Some(e) => e.1 += pa * p,
                        None => succ[s].push((t, pa * p)),
                    }
                }
            }
        }
    }
    let mut pred: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (s, edges) in succ.iter().enumerate() {
        for &(t, _) in edges {
            pred[t].push(s);
        }
    }
    let backwards = |from: &[usize]| -> Vec<bool> {
        let mut seen = vec![false; n];
        let mut stack: Vec<usize> = from.to_vec();
        for &s in from {
            seen[s] = true;
        }
        while let Some(s) = stack.pop() {
            for &p in &pred[s] {
                if !seen[p] {
                    seen[p] = true;
                    stack.push(p);
                }
            }
        }
        seen
    };
    // Cells that can reach the goal; the others never do; cells that can reach those take ∞.
    let reaches_goal = backwards(&[goal]);
    let stuck: Vec<usize> = acting_cells(map).filter(|&s| !reaches_goal[s]).collect();
    let doomed = backwards(&stuck);
    let finite: Vec<usize> = acting_cells(map).filter(|&s| !doomed[s]).collect();
    let mut slot = vec![usize::MAX; n];
    for (i, &s) in finite.iter().enumerate() {
        slot[s] = i;
    }
    let m = finite.len();
    let mut a = DMatrix::<f64>::identity(m, m);
    for (i, &s) in finite.iter().enumerate() {
        for &(t, p) in &succ[s] {
            if t != goal {
                a[(i, slot[t])] -= p;
            }
        }
    }
    let mut v = vec![f64::INFINITY; n];
    v[goal] = 0.0;
    if m == 0 {
        return v;
    }
    let b = DVector::<f64>::from_element(m, 1.0);
    if let Some(x) = a.lu().solve(&b) {
        for (i, &s) in finite.iter().enumerate() {
            v[s] = x[i];
        }
    }
    v
}

/// V*_0(s): the optimal expected undiscounted return of a `steps`-step episode started in `s`,
/// by backward induction (module docs). NaN for obstacles, 0 at the goal.
pub fn optimal_returns(map: &GridMap, success_prob: f64, steps: usize) -> Vec<f64> {
    let model = model(map, success_prob);
    let goal = map.goal();
    let cells: Vec<usize> = acting_cells(map).collect();
    // next[s] = V*_{k+1}(s), the value with k + 1 steps taken.
    let mut next = vec![0.0; map.cells()];
    let mut now = vec![0.0; map.cells()];
    for k in (0..steps).rev() {
        let goal_reward = (steps - (k + 1)) as f64;
        for &s in &cells {
            now[s] = (0..4)
                .map(|a| {
                    model[s][a]
                        .iter()
                        .map(|&(t, p)| {
                            p * if t == goal {
                                goal_reward
                            } else {
                                -1.0 + next[t]
                            }
                        })
                        .sum::<f64>()
                })
                .fold(f64::NEG_INFINITY, f64::max);
        }
        std::mem::swap(&mut now, &mut next);
    }
    for (s, v) in next.iter_mut().enumerate() {
        if map.is_blocked(s) {
            *v = f64::NAN;
        } else if s == goal {
            *v = 0.0;
        }
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A corridor S . . G with deterministic moves: E* = distance, return T + 1 − 2t.
    #[test]
    fn deterministic_corridor() {
        let map = GridMap::parse("S..G").unwrap();
        let (e, policy, _) = expected_steps_to_goal(&map, 1.0);
        assert_eq!(&e[..3], &[3.0, 2.0, 1.0]);
        assert_eq!(e[3], 0.0);
        assert_eq!(&policy[..3], &[3, 3, 3]);
        let v = optimal_returns(&map, 1.0, 10);
        assert_eq!(v[0], 10.0 + 1.0 - 6.0);
    }

    /// A one-dimensional chain with slips solved by hand: in a 1×2 map S G with success p, the
    /// right action reaches G with probability p + (1 − p)/4, so E = 1 / (p + (1 − p)/4).
    #[test]
    fn two_cell_chain_matches_the_geometric_law() {
        let map = GridMap::parse("SG").unwrap();
        let (e, _, _) = expected_steps_to_goal(&map, 0.8);
        assert!((e[0] - 1.0 / 0.85).abs() < 1e-12, "{}", e[0]);
        let always_left = vec![[0.0, 0.0, 1.0, 0.0]; 2];
        let stay = evaluate_policy(&map, 0.8, &always_left).unwrap();
        assert!((stay[0] - 1.0 / 0.05).abs() < 1e-9, "{}", stay[0]);
        let never = evaluate_policy(&map, 1.0, &always_left).unwrap();
        assert_eq!(never[0], f64::INFINITY);
    }
}
