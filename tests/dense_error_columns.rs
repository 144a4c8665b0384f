//! The dense solve's error columns (docs/model.md eq. 73): the same scene solved again
//! with about half the divisions per direction, err = DENSE_ERR_FACTOR · |E(N) − E(N/2)|.

use polarad::geom::mesh::Layout;
use polarad::optics::stokes::{polarized_intensity, Stokes};
use polarad::optics::Polarization;
use polarad::progress::Silent;
use polarad::radiosity::{self, solve_with_error, CoarseSolve, Options, Solution};
use polarad::scene::Scene;
use std::path::Path;
use std::sync::OnceLock;

/// The paper room (1 m box, a disk lamp in the ceiling) cut `div` × `div` per face, with
/// Fresnel fraction `a` (a > 0 polarizes the light, Q ≠ 0 on the floor).
fn paper(div: usize, a: f64) -> Scene {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/paper_room.toml"
    ))
    .unwrap();
    let o = vec![
        format!("mesh.divisions={div}"),
        format!("materials.wall.fresnel_fraction={a}"),
    ];
    Scene::from_str(&text, Path::new("scenes/paper_room.toml"), &o).unwrap()
}

/// The N = 4 and 2N = 8 solves of [`paper`] with Fresnel fraction 0.6, each with its
/// error columns, solved once for the tests that read them.
struct Levels {
    fine: (Solution, Vec<Stokes>, CoarseSolve),
    reference: (Solution, Vec<Stokes>, CoarseSolve),
}

const FRESNEL_FRACTION: f64 = 0.6;

fn levels() -> &'static Levels {
    static LEVELS: OnceLock<Levels> = OnceLock::new();
    LEVELS.get_or_init(|| {
        let solve = |div| {
            solve_with_error(&paper(div, FRESNEL_FRACTION), &Options::default(), &Silent).unwrap()
        };
        Levels {
            fine: solve(4),
            reference: solve(8),
        }
    })
}

/// The coarser cut halves every part's divisions, rounding up, keeps a part of one cell
/// whole, and covers each part with the same area; everything but the patches (parts,
/// luminaires, detectors) is the scene's own.
#[test]
fn the_coarser_cut_halves_the_divisions_and_covers_the_same_parts() {
    let text = "[mesh]\ndivisions = 5\n[materials.w]\nlambert = 0.5\n\
        [[surfaces]]\ntype = \"box\"\nmin = [0,0,0]\nmax = [1,1,1]\nmaterial = \"w\"\n\
        [[surfaces]]\nname = \"tile\"\ntype = \"quad\"\norigin = [0.2,0.2,0.5]\n\
        edge1 = [0.2,0,0]\nedge2 = [0,0.2,0]\ndivisions = [1, 4]\nmaterial = \"w\"\n\
        [[surfaces]]\nname = \"tri\"\ntype = \"triangle\"\nvertices = [[0.6,0.2,0.4],[0.8,0.2,0.4],[0.6,0.4,0.4]]\n\
        divisions = 3\nmaterial = \"w\"\n\
        [[luminaires]]\ntype = \"disk\"\ncenter = [0.5,0.5,1]\nnormal = [0,0,-1]\nradius = 0.05\nflux = 1\n\
        [[detectors]]\nname = \"c\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0.5,0.5,0]]\n";
    let fine = Scene::from_str(text, Path::new("t.toml"), &[]).unwrap_or_else(|e| panic!("{e}"));
    let coarse = fine.coarsened();
    assert_eq!(coarse.parts.len(), fine.parts.len());
    assert_eq!(coarse.detectors.len(), fine.detectors.len());
    assert_eq!(coarse.luminaires.len(), fine.luminaires.len());
    let mut next = 0;
    for (f, c) in fine.parts.iter().zip(&coarse.parts) {
        let want = match f.layout.layout {
            Layout::Grid { n1, n2 } => Layout::Grid {
                n1: n1.div_ceil(2),
                n2: n2.div_ceil(2),
            },
            Layout::Triangles { n } => Layout::Triangles { n: n.div_ceil(2) },
            Layout::Polar { rings, sectors } => Layout::Polar {
                rings: rings.div_ceil(2),
                sectors: sectors.div_ceil(2),
            },
        };
        assert_eq!(c.layout.layout, want, "part {}", f.name);
        assert_eq!(c.layout.first, next);
        next += c.layout.len();
        let area: f64 = c.layout.patches().map(|i| coarse.patches[i].area).sum();
        assert!((area - f.region.area()).abs() < 1e-12 * f.region.area());
        for i in c.layout.patches() {
            assert_eq!(coarse.patches[i].part, fine.patches[f.layout.first].part);
            assert_eq!(c.layout.locate(coarse.patches[i].centroid), i);
        }
    }
    assert_eq!(next, coarse.patches.len());
    // 6 faces of 5 × 5 → 3 × 3, the tile 1 × 4 → 1 × 2, the triangle's 9 → 4 patches.
    assert_eq!(fine.patches.len(), 6 * 25 + 4 + 9);
    assert_eq!(coarse.patches.len(), 6 * 9 + 2 + 4);
}

/// The error columns cover the discretization error. The reference is the solve at twice
/// the divisions, E(2N), itself with error columns; by the triangle inequality, if each
/// solve's columns bound its own error against the exact E,
///
///   |E(N) − E(2N)| ≤ err(N) + err(2N)        (I, and the length of (Q, U, V)),
///
/// which is asserted at every detector of the paper room at N = 4 (2N = 8; the N/2 solve
/// behind err(N) has 2 × 2 patches per face) with a = 0.6, where the walls polarize the
/// light. The floor's irradiance converges like h^p with p ≈ 1.7–1.9 at most detectors
/// (E(2N) − E(N) is about 0.3 × (E(N) − E(N/2)), docs/model.md eq. 73), but with the
/// detector's place against the cut the two differences can change sign; the test below
/// shows the bound failing with a smaller factor. err > 0 where the mesh matters: at every
/// detector I_err exceeds 1e-6 of I (the N/2 and N solves differ by 0.009–4.2% of I there),
/// and Q_err is positive.
#[test]
fn error_columns_cover_the_difference_to_the_finer_solve() {
    let l = levels();
    let (fine, err, coarse) = &l.fine;
    assert_eq!(coarse.patches, 6 * 2 * 2);
    let (reference, ref_err, _) = &l.reference;
    let mut worst = [0.0f64; 2];
    for d in 0..fine.detectors.len() {
        let (e, r) = (&fine.detectors[d], &reference.detectors[d]);
        let diff = e - r;
        let di = diff[0].abs();
        let bi = err[d][0] + ref_err[d][0];
        assert!(
            di <= bi,
            "detector {d}: |I(4) − I(8)| = {di:.3e} > I_err(4) + I_err(8) = {bi:.3e}"
        );
        assert!(err[d][0] > 1e-6 * e[0], "detector {d}: I_err {}", err[d][0]);
        let dp = polarized_intensity(&diff);
        let bp = err[d][1] + ref_err[d][1];
        assert!(
            dp <= bp,
            "detector {d}: |(Q,U,V)(4) − (Q,U,V)(8)| = {dp:.3e} > Q_err(4) + Q_err(8) = {bp:.3e}"
        );
        assert_eq!(err[d][1], err[d][2]);
        assert_eq!(err[d][1], err[d][3]);
        assert!(err[d][1] > 0.0, "detector {d}: Q_err = 0");
        worst[0] = worst[0].max(di / bi);
        worst[1] = worst[1].max(dp / bp);
    }
    eprintln!(
        "largest share of the bound used: I {:.3}, (Q, U, V) {:.3}",
        worst[0], worst[1]
    );
}

/// The test above can fail: with the factor 1/3 that Richardson extrapolation gives for
/// an error falling as h² (2^p − 1 = 3), instead of [`radiosity::DENSE_ERR_FACTOR`],
/// detectors of the N = 4 paper room (a = 0.6) fall outside its bound (there the largest
/// share of the bound used is 0.44 in I at the factor 2, so any factor below about 0.9
/// fails).
#[test]
fn the_factor_of_an_h_squared_extrapolation_would_not_cover_the_error() {
    let l = levels();
    let ((f4, _, c4), (f8, _, c8)) = (&l.fine, &l.reference);
    let with = |factor: f64, f: &[Stokes], c: &[Stokes]| -> Vec<Stokes> {
        f.iter()
            .zip(c)
            .map(|(x, y)| {
                polarad::radiosity::levels::two_level_error(
                    x,
                    y,
                    factor,
                    0.0,
                    Polarization::Polarized,
                )
            })
            .collect()
    };
    let uncovered = |factor: f64| {
        let (e4, e8) = (
            with(factor, &f4.detectors, &c4.solution.detectors),
            with(factor, &f8.detectors, &c8.solution.detectors),
        );
        (0..f4.detectors.len())
            .filter(|&d| {
                let diff = f4.detectors[d] - f8.detectors[d];
                diff[0].abs() > e4[d][0] + e8[d][0]
                    || polarized_intensity(&diff) > e4[d][1] + e8[d][1]
            })
            .count()
    };
    assert_eq!(uncovered(radiosity::DENSE_ERR_FACTOR), 0);
    let n = uncovered(1.0 / 3.0);
    eprintln!(
        "factor 1/3: {n} of {} detectors uncovered",
        f4.detectors.len()
    );
    assert!(n > 0, "the factor 1/3 covers every detector");
}

/// With `--scalar` only ρ11 is transported: Q = U = V = 0 on both cuts, so their error
/// columns are 0, and I_err is positive.
#[test]
fn scalar_solve_has_no_polarized_error() {
    let opts = Options {
        polarization: Polarization::Scalar,
        ..Default::default()
    };
    let (fine, err, _) = solve_with_error(&paper(4, 0.6), &opts, &Silent).unwrap();
    for (d, e) in err.iter().enumerate() {
        assert!(
            e[0] > 1e-6 * fine.detectors[d][0],
            "detector {d}: I_err {}",
            e[0]
        );
        assert_eq!([e[1], e[2], e[3]], [0.0; 3], "detector {d}");
    }
}
