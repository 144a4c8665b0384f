//! Stokes vectors and Mueller matrices (docs/model.md §1, eq. 1; the rotator R(φ): eqs. 6, 9).
//!
//! A Stokes vector S = (I, Q, U, V) is always expressed in a reference frame
//! (x, y = d × x) perpendicular to the propagation direction d:
//! Q = |Ex|² − |Ey|², U = 2 Re(Ex Ey*), V = 2 Im(Ex* Ey) (Mitsuba 3's convention).

use nalgebra::{Matrix4, Vector4};

/// A Stokes 4-vector (I, Q, U, V).
pub type Stokes = Vector4<f64>;
/// A 4×4 Mueller matrix acting on Stokes vectors.
pub type Mueller = Matrix4<f64>;

/// Unpolarized light of intensity `i`.
pub fn unpolarized(i: f64) -> Stokes {
    Stokes::new(i, 0.0, 0.0, 0.0)
}

/// Polarized intensity I_p = sqrt(Q² + U² + V²): the length of the polarized part, the
/// same in every reference frame (a rotation, eq. 6, turns Q into U and keeps V).
pub fn polarized_intensity(s: &Stokes) -> f64 {
    (s[1] * s[1] + s[2] * s[2] + s[3] * s[3]).sqrt()
}

/// Degree of polarization I_p / I ([`polarized_intensity`]; 0 for I = 0).
pub fn degree_of_polarization(s: &Stokes) -> f64 {
    if s[0] == 0.0 {
        return 0.0;
    }
    polarized_intensity(s) / s[0].abs()
}

/// E11 = diag(1, 0, 0, 0): keeps the intensity, drops the polarization.
pub fn e11() -> Mueller {
    let mut m = Mueller::zeros();
    m[(0, 0)] = 1.0;
    m
}

/// A frame rotation R(φ), stored as (cos 2φ, sin 2φ) so that it can be formed from dot
/// products without trigonometric calls (docs/model.md eq. 7):
///
/// R(φ) = [[1,0,0,0],[0,cos2φ,sin2φ,0],[0,−sin2φ,cos2φ,0],[0,0,0,1]]
/// maps S in frame 1 to S in frame 2 (Mitsuba's `rotator(φ)`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotator {
    pub cos2: f64,
    pub sin2: f64,
}

impl Rotator {
    pub const IDENTITY: Rotator = Rotator {
        cos2: 1.0,
        sin2: 0.0,
    };

    /// R(φ) from the angle itself (for tests and user input; the transport uses
    /// [`crate::optics::frames::rotation_between`]).
    pub fn from_angle(phi: f64) -> Self {
        let (s, c) = (2.0 * phi).sin_cos();
        Rotator { cos2: c, sin2: s }
    }

    /// The 4×4 Mueller matrix of this rotation.
    pub fn matrix(&self) -> Mueller {
        let (c, s) = (self.cos2, self.sin2);
        Mueller::new(
            1.0, 0.0, 0.0, 0.0, //
            0.0, c, s, 0.0, //
            0.0, -s, c, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        )
    }

    /// R(φ)·S without forming the matrix.
    #[inline]
    pub fn apply(&self, s: &Stokes) -> Stokes {
        Stokes::new(
            s[0],
            self.cos2 * s[1] + self.sin2 * s[2],
            -self.sin2 * s[1] + self.cos2 * s[2],
            s[3],
        )
    }

    /// M·R(φ) without a full matrix product (only columns 1 and 2 mix).
    #[inline]
    pub fn right_multiply(&self, m: &Mueller) -> Mueller {
        let mut out = *m;
        for r in 0..4 {
            let a = m[(r, 1)];
            let b = m[(r, 2)];
            out[(r, 1)] = a * self.cos2 - b * self.sin2;
            out[(r, 2)] = a * self.sin2 + b * self.cos2;
        }
        out
    }

    /// R(a)·R(b) = R(a + b).
    pub fn compose(&self, other: &Rotator) -> Rotator {
        Rotator {
            cos2: self.cos2 * other.cos2 - self.sin2 * other.sin2,
            sin2: self.sin2 * other.cos2 + self.cos2 * other.sin2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rotator_apply_equals_matrix_product() {
        let r = Rotator::from_angle(0.37);
        let s = Stokes::new(1.0, 0.3, -0.2, 0.1);
        assert_relative_eq!(r.apply(&s), r.matrix() * s, epsilon = 1e-15);
        let m = Mueller::from_fn(|i, j| (i * 4 + j) as f64 * 0.1 - 0.5);
        assert_relative_eq!(r.right_multiply(&m), m * r.matrix(), epsilon = 1e-14);
    }

    #[test]
    fn degree_of_polarization_of_pure_states() {
        assert_eq!(degree_of_polarization(&unpolarized(2.0)), 0.0);
        assert_relative_eq!(
            degree_of_polarization(&Stokes::new(2.0, 0.0, 0.0, -2.0)),
            1.0
        );
    }
}
