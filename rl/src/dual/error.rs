//! What can be wrong with the arrays of a REPS or HiREPS dual problem.

/// Why a REPS or HiREPS problem cannot be solved: each variant names what was wrong with its
/// arrays and what was expected.
///
/// A dual that stops at its iteration cap is not an error: the solution says so in its
/// `converged` field. The weighters map a `DualError` into the framework's
/// [`Error::Numerical`](optinf_framework::Error::Numerical) with their place; the message is the
/// variant's text (the `From<DualError> for String` below, so that `Error::numerical(place, e)`
/// takes it directly).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DualError {
    /// There are no samples (no rewards).
    #[error("no samples")]
    NoSamples,
    /// Δφ does not have one row per reward.
    #[error("{rows} feature rows for {rewards} rewards")]
    FeatureRows {
        /// Rows of Δφ.
        rows: usize,
        /// Number of rewards.
        rewards: usize,
    },
    /// A reward or a feature difference is NaN or infinite.
    #[error("rewards and features must be finite, found {value}")]
    NonFinite {
        /// The first such value.
        value: f64,
    },
    /// The log-responsibilities are not an N × K matrix with K ≥ 1.
    #[error("responsibilities are {rows}×{cols}, expected {samples}×K with K ≥ 1")]
    ResponsibilityShape {
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
        /// N, the number of rewards.
        samples: usize,
    },
    /// A log-responsibility is NaN, +∞ or above 0 (a probability above 1).
    #[error("log-responsibilities must be ≤ 0 (probabilities ≤ 1; −∞ for 0), found {value}")]
    LogResponsibility {
        /// The first such value.
        value: f64,
    },
    /// A sample whose responsibilities are all 0 (every λ_io = −∞): it has no weight to give.
    #[error("sample {sample} has zero responsibility for every option")]
    ZeroResponsibility {
        /// The sample's index.
        sample: usize,
    },
}

impl From<DualError> for String {
    fn from(e: DualError) -> String {
        e.to_string()
    }
}
