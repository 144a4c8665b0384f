//! Fresnel reflection for a complex index η = n + ik (docs/model.md §3, eqs. 11–15; Mitsuba 3 `mueller.h` `specular_reflection`).

use crate::optics::stokes::Mueller;
use nalgebra::Complex;

/// Complex amplitudes (r_s, r_p) for cos θi = `cos_i` ∈ (0, 1] and η = n + i|k|:
///
/// r_s = (c − η cos θt)/(c + η cos θt),  r_p = (η c − cos θt)/(η c + cos θt),
/// η sin θt = sin θi, with the principal square root for cos θt (continuous in k ≥ 0).
/// The sign of k is ignored: n + ik and n − ik describe the same material.
pub fn amplitudes(cos_i: f64, n: f64, k: f64) -> (Complex<f64>, Complex<f64>) {
    let eta = Complex::new(n, k.abs());
    let c = Complex::new(cos_i, 0.0);
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    // cos² θt = 1 − sin² θi / η²
    let cos_t = (Complex::new(1.0, 0.0) - sin2_i / (eta * eta)).sqrt();
    let rs = (c - eta * cos_t) / (c + eta * cos_t);
    let rp = (eta * c - cos_t) / (eta * c + cos_t);
    (rs, rp)
}

/// The Fresnel entries (A, B, C, S) of docs/model.md eq. 14 at cos θi = `cos_i`.
///
/// A = (Rs + Rp)/2, B = (Rs − Rp)/2, C + iS = r_p conj(r_s) = sqrt(Rs Rp) e^{iΔ},
/// Δ = arg r_p − arg r_s (so C = S = 0 where Rs Rp = 0, with no trigonometry).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FresnelEntries {
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub s: f64,
}

pub fn entries(cos_i: f64, n: f64, k: f64) -> FresnelEntries {
    if cos_i <= 0.0 {
        // Grazing incidence: the identity.
        return FresnelEntries {
            a: 1.0,
            b: 0.0,
            c: 1.0,
            s: 0.0,
        };
    }
    let (rs, rp) = amplitudes(cos_i.min(1.0), n, k);
    let big_rs = rs.norm_sqr();
    let big_rp = rp.norm_sqr();
    let z = rp * rs.conj();
    FresnelEntries {
        a: 0.5 * (big_rs + big_rp),
        b: 0.5 * (big_rs - big_rp),
        c: z.re,
        // The physical phase difference with e^{+iωt} is that of η = n − ik
        // (Mitsuba's internal convention): conjugating η flips the sign of Δ.
        s: -z.im,
    }
}

impl FresnelEntries {
    /// M_F = [[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, −S], [0, 0, S, C]] in the incoming
    /// and outgoing meridian frames.
    pub fn matrix(&self) -> Mueller {
        let FresnelEntries { a, b, c, s } = *self;
        Mueller::new(
            a, b, 0.0, 0.0, //
            b, a, 0.0, 0.0, //
            0.0, 0.0, c, -s, //
            0.0, 0.0, s, c,
        )
    }
}

/// The Fresnel Mueller matrix M_F(θi; η).
pub fn mueller(cos_i: f64, n: f64, k: f64) -> Mueller {
    entries(cos_i, n, k).matrix()
}

/// Unpolarized Fresnel reflectance (Rs + Rp)/2.
pub fn reflectance(cos_i: f64, n: f64, k: f64) -> f64 {
    entries(cos_i, n, k).a
}

/// Degree of the polynomial pieces of [`FresnelTable`].
pub const TABLE_DEGREE: usize = 7;
/// Largest refinement level of [`FresnelTable`]: pieces are at least 2^-14 wide in cos θi.
pub const TABLE_MAX_LEVEL: u32 = 14;
/// The a-posteriori error every piece of [`FresnelTable`] must meet at its check points
/// (10× below the 1e-9 the table promises between them; docs/model.md eq. 56).
pub const TABLE_TOLERANCE: f64 = 1e-10;

/// One polynomial piece on [lo, lo + width] in cos θi: the four entries (A, B, C, S) as
/// polynomials of degree [`TABLE_DEGREE`] in x = 2(c − lo)/width − 1 ∈ [−1, 1],
/// monomial coefficients, lowest first (each a 4-lane [A, B, C, S]). `exact` marks a piece
/// that did not meet the tolerance at the largest level: there the exact formula is used.
#[derive(Clone, Debug)]
struct Piece {
    lo: f64,
    scale: f64,
    coef: [[f64; 4]; TABLE_DEGREE + 1],
    exact: bool,
}

/// The Fresnel entries (A, B, C, S) of one index of refraction η = n + ik, tabulated in
/// cos θi ∈ (0, 1] (docs/model.md eq. 56): piecewise Chebyshev interpolants of degree
/// [`TABLE_DEGREE`] on dyadic intervals, each interval halved until the interpolant
/// matches [`entries`] to [`TABLE_TOLERANCE`] at 4(degree + 1) + 1 evenly spaced check
/// points (endpoints included). The functions are analytic on [0, 1] except at a branch
/// point c = sqrt(1 − n²) when k = 0 and n < 1; where a piece fails at
/// [`TABLE_MAX_LEVEL`] (there, or for |η| so large or small that its features near
/// grazing are narrower than 2^-14) it falls back to the exact formula, so the table is
/// never worse than the tolerance at the check points. Refinement concentrates near
/// grazing incidence (cos θi ≲ 1/|η|, where r_p swings through the Brewster zero) and
/// wherever the entries bend; a dielectric n = 1.5 needs a handful of pieces, a metal
/// or n = 1e3 a few dozen (a few kB). Lookup is O(1): a uniform index over the finest
/// level maps cos θi to its piece.
#[derive(Clone, Debug)]
pub struct FresnelTable {
    n: f64,
    k: f64,
    pieces: Vec<Piece>,
    /// Piece index of each of the 2^level uniform cells of (0, 1], level the finest of
    /// the pieces'.
    index: Vec<u16>,
}

/// Chebyshev points of the first kind on [−1, 1]: x_j = cos(π(j + 1/2)/(degree + 1)).
fn cheb_nodes() -> [f64; TABLE_DEGREE + 1] {
    let m = (TABLE_DEGREE + 1) as f64;
    std::array::from_fn(|j| (std::f64::consts::PI * (j as f64 + 0.5) / m).cos())
}

impl FresnelTable {
    /// The table of η = n + ik with the default tolerance and largest level.
    pub fn new(n: f64, k: f64) -> FresnelTable {
        FresnelTable::with(n, k, TABLE_TOLERANCE, TABLE_MAX_LEVEL)
    }

    /// The table with a given check tolerance and largest level (≤ 15). A loose
    /// tolerance gives a coarse table (used by the tests to show that their check can
    /// fail).
    pub fn with(n: f64, k: f64, tolerance: f64, max_level: u32) -> FresnelTable {
        let k = k.abs();
        let max_level = max_level.min(15);
        // (lo, level) of the accepted pieces, in increasing order of lo (depth-first).
        let mut pieces = Vec::new();
        let mut stack = vec![(0u64, 0u32)];
        while let Some((i, level)) = stack.pop() {
            let width = 1.0 / (1u64 << level) as f64;
            let lo = i as f64 * width;
            let (piece, err) = Piece::fit(lo, width, n, k);
            if err <= tolerance || level >= max_level {
                pieces.push((
                    level,
                    Piece {
                        exact: err > tolerance,
                        ..piece
                    },
                ));
            } else {
                // Right half first so that the left half is popped (and stored) first.
                stack.push((2 * i + 1, level + 1));
                stack.push((2 * i, level + 1));
            }
        }
        let level = pieces.iter().map(|(l, _)| *l).max().unwrap_or(0);
        let mut index = Vec::with_capacity(1 << level);
        for (p, (l, _)) in pieces.iter().enumerate() {
            for _ in 0..(1usize << (level - l)) {
                index.push(p as u16);
            }
        }
        FresnelTable {
            n,
            k,
            pieces: pieces.into_iter().map(|(_, p)| p).collect(),
            index,
        }
    }

    /// The (n, |k|) the table was built for.
    pub fn ior(&self) -> (f64, f64) {
        (self.n, self.k)
    }

    /// Number of polynomial pieces, and how many of them fall back to the exact formula.
    pub fn pieces(&self) -> (usize, usize) {
        (
            self.pieces.len(),
            self.pieces.iter().filter(|p| p.exact).count(),
        )
    }

    /// Bytes held by the table.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + self.pieces.len() * std::mem::size_of::<Piece>()
            + self.index.len() * std::mem::size_of::<u16>()
    }

    #[inline]
    fn piece(&self, c: f64) -> &Piece {
        let cells = self.index.len();
        let cell = ((c * cells as f64) as usize).min(cells - 1);
        &self.pieces[self.index[cell] as usize]
    }

    /// (A, B, C, S) at cos θi = `cos_i`, as [`entries`] (to 1e-9; at cos θi ≤ 0 or NaN,
    /// [`entries`] itself).
    #[inline]
    pub fn entries(&self, cos_i: f64) -> FresnelEntries {
        if cos_i.is_nan() || cos_i <= 0.0 {
            return entries(cos_i, self.n, self.k);
        }
        let c = cos_i.min(1.0);
        let p = self.piece(c);
        if p.exact {
            return entries(c, self.n, self.k);
        }
        let x = (c - p.lo) * p.scale - 1.0;
        let mut v = p.coef[TABLE_DEGREE];
        for coef in p.coef[..TABLE_DEGREE].iter().rev() {
            for (v, a) in v.iter_mut().zip(coef) {
                *v = *v * x + a;
            }
        }
        FresnelEntries {
            a: v[0],
            b: v[1],
            c: v[2],
            s: v[3],
        }
    }

    /// A = (Rs + Rp)/2 alone (the unpolarized reflectance), as [`reflectance`].
    #[inline]
    pub fn reflectance(&self, cos_i: f64) -> f64 {
        if cos_i.is_nan() || cos_i <= 0.0 {
            return reflectance(cos_i, self.n, self.k);
        }
        let c = cos_i.min(1.0);
        let p = self.piece(c);
        if p.exact {
            return reflectance(c, self.n, self.k);
        }
        let x = (c - p.lo) * p.scale - 1.0;
        let mut v = p.coef[TABLE_DEGREE][0];
        for coef in p.coef[..TABLE_DEGREE].iter().rev() {
            v = v * x + coef[0];
        }
        v
    }
}

impl Piece {
    /// The Chebyshev interpolant of the entries on [lo, lo + width] and its largest error
    /// at the check points.
    fn fit(lo: f64, width: f64, n: f64, k: f64) -> (Piece, f64) {
        const M: usize = TABLE_DEGREE + 1;
        let nodes = cheb_nodes();
        let at = |x: f64| {
            let e = entries(lo + 0.5 * width * (x + 1.0), n, k);
            [e.a, e.b, e.c, e.s]
        };
        let values: [[f64; 4]; M] = std::array::from_fn(|j| at(nodes[j]));
        // Chebyshev coefficients a_m = (2/M) Σ_j f(x_j) T_m(x_j), a_0 halved, with
        // T_m(x_j) = cos(π m (j + 1/2)/M).
        let mut cheb = [[0.0; 4]; M];
        for (m, a) in cheb.iter_mut().enumerate() {
            for (j, f) in values.iter().enumerate() {
                let t = (std::f64::consts::PI * m as f64 * (j as f64 + 0.5) / M as f64).cos();
                for l in 0..4 {
                    a[l] += 2.0 / M as f64 * f[l] * t;
                }
            }
        }
        for a in cheb[0].iter_mut() {
            *a *= 0.5;
        }
        // Monomial coefficients: T_0 = 1, T_1 = x, T_{m+1} = 2x T_m − T_{m−1}.
        let mut t_prev = [0.0; M];
        let mut t_cur = [0.0; M];
        t_prev[0] = 1.0;
        t_cur[1] = 1.0;
        let mut coef = [[0.0; 4]; M];
        for (m, a) in cheb.iter().enumerate() {
            let t = match m {
                0 => t_prev,
                1 => t_cur,
                _ => {
                    let mut next = [0.0; M];
                    for i in 0..M {
                        next[i] = -t_prev[i] + if i > 0 { 2.0 * t_cur[i - 1] } else { 0.0 };
                    }
                    t_prev = t_cur;
                    t_cur = next;
                    next
                }
            };
            for (i, ti) in t.iter().enumerate() {
                for l in 0..4 {
                    coef[i][l] += a[l] * ti;
                }
            }
        }
        let piece = Piece {
            lo,
            scale: 2.0 / width,
            coef,
            exact: false,
        };
        let checks = 4 * M;
        let mut err: f64 = 0.0;
        for i in 0..=checks {
            let x = -1.0 + 2.0 * i as f64 / checks as f64;
            let want = at(x);
            let mut v = coef[TABLE_DEGREE];
            for c in coef[..TABLE_DEGREE].iter().rev() {
                for (v, a) in v.iter_mut().zip(c) {
                    *v = *v * x + a;
                }
            }
            for l in 0..4 {
                // A NaN (which `entries` never gives on (0, 1]) must not pass.
                let d = (v[l] - want[l]).abs();
                err = if d.is_nan() {
                    f64::INFINITY
                } else {
                    err.max(d)
                };
            }
        }
        (piece, err)
    }
}
