//! Activation policies π(o|s) (Sect. 2.2.2, Eq. 15).

pub mod softmax;
pub mod tabular;
