//! Feature maps φ(s) (Sect. 2.2.2, "Feature representations").

pub mod bias;
pub mod concat;
pub mod fourier;
pub mod periodic;
pub mod polynomial;
pub mod tabular;
