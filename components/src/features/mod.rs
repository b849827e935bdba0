//! Feature maps φ(s) (Sect. 2.2.2, "Feature representations").

pub mod tabular;
