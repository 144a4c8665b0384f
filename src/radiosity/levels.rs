//! Error columns from two levels of one discretization (docs/model.md eqs. 68 and 73):
//! the difference of a detector's Stokes irradiance between a fine and a coarser solve,
//! times a factor, I from |Δ_I| and Q, U, V from the length of the polarized part of Δ.

use crate::optics::stokes::{polarized_intensity, Stokes};
use crate::transport::Polarization;

/// The error columns of one detector from its values on the fine level (`fine`) and the
/// coarser one (`coarse`), with Δ = fine − coarse:
///
///   I_err = factor · |Δ_I| + bound,   Q_err = U_err = V_err = factor · ‖(Δ_Q, Δ_U, Δ_V)‖ + bound.
///
/// The polarized components share the length of the polarized part of Δ
/// ([`polarized_intensity`]): rotating the detector's frame mixes Q and U (eq. 6) and a
/// retarder mixes U and V, so one component's difference alone can vanish by chance where
/// the polarized error does not; the length is the same in every frame. With
/// [`Polarization::Scalar`] Q = U = V = 0 on both levels, exactly (only ρ11 is
/// transported), so their columns are 0, not `bound`.
pub fn two_level_error(
    fine: &Stokes,
    coarse: &Stokes,
    factor: f64,
    bound: f64,
    polarization: Polarization,
) -> Stokes {
    let d = fine - coarse;
    let polarized = match polarization {
        Polarization::Polarized => polarized_intensity(&d) * factor + bound,
        Polarization::Scalar => 0.0,
    };
    Stokes::new(d[0].abs() * factor + bound, polarized, polarized, polarized)
}
