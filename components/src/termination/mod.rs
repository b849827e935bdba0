//! Termination policies π(b|s,ō) (Sect. 2.2.2, Eq. 14).

pub mod constant;
pub mod logistic;
pub mod tabular;
