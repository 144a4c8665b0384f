//! Applications of the library: experiments built from its public parts.

pub mod paper;
