//! Deterministic options `o = (I_o, π_o, β_o)` (**\[STD\]**: Sutton, Precup & Singh 1999;
//! `docs/algorithms.md#baselines`) with a target set `T_o`: `β_o(s) = 1` if `s ∈ T_o` or `s ∉ I_o`, else 0. A primitive
//! action is not stored here: the learner treats choices `0..4` as the primitives and choice
//! `4 + k` as option `k` of the [`OptionSet`].

use optinf_framework::error::{Error, Result};

use crate::experience::N_ACTIONS;

/// One deterministic option (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct GridOption {
    initiation: Vec<bool>,
    targets: Vec<bool>,
    policy: Vec<usize>,
}

impl GridOption {
    /// An option over `cells` states with initiation set `initiation`, target set `targets` and
    /// `policy[s]` the action in state `s` (read only for `s ∈ I_o`).
    ///
    /// Errors: an empty initiation set, an empty target set, a state outside `0..cells`, a
    /// policy of another length or with an action `≥ 4`. Targets are removed from `I_o`
    /// (as Q-Cut's `I_o = N_s \ T_o`).
    pub fn new(
        cells: usize,
        initiation: &[usize],
        targets: &[usize],
        policy: Vec<usize>,
    ) -> Result<Self> {
        const PLACE: &str = "option";
        let mut init = vec![false; cells];
        let mut target = vec![false; cells];
        for (name, set, mask) in [
            ("initiation", initiation, &mut init),
            ("target", targets, &mut target),
        ] {
            for &s in set {
                if s >= cells {
                    return Err(Error::input(
                        PLACE,
                        format!("{name} state {s} is outside the {cells} states"),
                    ));
                }
                mask[s] = true;
            }
        }
        for s in 0..cells {
            if target[s] {
                init[s] = false;
            }
        }
        if !init.iter().any(|&b| b) {
            return Err(Error::input(
                PLACE,
                "the initiation set (minus the targets) is empty",
            ));
        }
        if !target.iter().any(|&b| b) {
            return Err(Error::input(PLACE, "the target set is empty"));
        }
        if policy.len() != cells || policy.iter().any(|&a| a >= N_ACTIONS) {
            return Err(Error::input(
                PLACE,
                format!(
                    "the policy must give one action in 0..{N_ACTIONS} for each of the {cells} states"
                ),
            ));
        }
        Ok(GridOption {
            initiation: init,
            targets: target,
            policy,
        })
    }

    /// Whether the option can start in `s` (`s ∈ I_o`).
    pub fn can_start(&self, s: usize) -> bool {
        self.initiation.get(s).copied().unwrap_or(false)
    }

    /// Whether `s ∈ T_o`.
    pub fn is_target(&self, s: usize) -> bool {
        self.targets.get(s).copied().unwrap_or(false)
    }

    /// `β_o(s)`: 1 in a target or outside `I_o`, else 0.
    pub fn terminates(&self, s: usize) -> bool {
        self.is_target(s) || !self.can_start(s)
    }

    /// `π_o(s)`.
    pub fn action(&self, s: usize) -> usize {
        self.policy.get(s).copied().unwrap_or(0)
    }

    /// `I_o`, increasing.
    pub fn initiation(&self) -> Vec<usize> {
        (0..self.initiation.len())
            .filter(|&s| self.initiation[s])
            .collect()
    }

    /// `T_o`, increasing.
    pub fn targets(&self) -> Vec<usize> {
        (0..self.targets.len())
            .filter(|&s| self.targets[s])
            .collect()
    }

    /// `(s, π_o(s))` for `s ∈ I_o`, increasing in `s`.
    pub fn policy_pairs(&self) -> Vec<(usize, usize)> {
        self.initiation()
            .into_iter()
            .map(|s| (s, self.policy[s]))
            .collect()
    }
}

/// The options of an agent, with the list of options available in each state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OptionSet {
    options: Vec<GridOption>,
    available: Vec<Vec<usize>>,
}

impl OptionSet {
    /// No options over `cells` states.
    pub fn new(cells: usize) -> Self {
        OptionSet {
            options: Vec::new(),
            available: vec![Vec::new(); cells],
        }
    }

    /// Adds `option`; returns its index.
    pub fn push(&mut self, option: GridOption) -> usize {
        let k = self.options.len();
        for s in option.initiation() {
            if let Some(list) = self.available.get_mut(s) {
                list.push(k);
            }
        }
        self.options.push(option);
        k
    }

    /// Number of options.
    pub fn len(&self) -> usize {
        self.options.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.options.is_empty()
    }

    /// Option `k`.
    pub fn get(&self, k: usize) -> Option<&GridOption> {
        self.options.get(k)
    }

    /// The options, in the order they were added.
    pub fn iter(&self) -> impl Iterator<Item = &GridOption> {
        self.options.iter()
    }

    /// The indices of the options with `s ∈ I_o`, increasing.
    pub fn available(&self, s: usize) -> &[usize] {
        self.available.get(s).map_or(&[], Vec::as_slice)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn termination_follows_the_sets() {
        let o = GridOption::new(4, &[0, 1, 2], &[2], vec![3; 4]).unwrap();
        assert_eq!(o.initiation(), [0, 1]);
        assert!(!o.terminates(0));
        assert!(o.terminates(2));
        assert!(o.terminates(3));
        let mut set = OptionSet::new(4);
        set.push(o);
        assert_eq!(set.available(1), [0]);
        assert!(set.available(2).is_empty());
        assert!(GridOption::new(4, &[2], &[2], vec![0; 4]).is_err());
        assert!(GridOption::new(4, &[0], &[7], vec![0; 4]).is_err());
        assert!(GridOption::new(4, &[0], &[1], vec![4; 4]).is_err());
    }
}
