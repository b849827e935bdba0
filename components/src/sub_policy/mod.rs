//! Sub-policies π(a|s,o) (Sect. 2.2.2, Eq. 16).

pub mod categorical;
pub mod linear_gaussian;
pub mod softmax;
pub mod tabular;
