//! The deterministic solver: closure, reciprocity, physics limits (docs/model.md §5–6,
//! ORACLES.md enclosures), solver agreement and occlusion.

use glam::DVec3;
use polarad::optics::Polarization;
use polarad::progress::Silent;
use polarad::radiosity::assembly::{point_from_source, Accuracy, Response, Source};
use polarad::radiosity::solvers::{self, SolverKind};
use polarad::radiosity::{assemble, solve, Options};
use polarad::scene::Scene;
use polarad::transport::SurfacePoint;
use std::f64::consts::PI;
use std::path::Path;

use crate::common;

fn scene(text: &str, overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::from_str(text, Path::new("test.toml"), &o).unwrap_or_else(|e| panic!("{e}"))
}

fn paper(overrides: &[&str]) -> Scene {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/paper_room.toml"
    ))
    .unwrap();
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::from_str(&text, Path::new("scenes/paper_room.toml"), &o).unwrap()
}

fn closed_box(div: usize, lambert: f64, extra_material: &str) -> String {
    format!(
        "[mesh]\ndivisions = {div}\n[materials.w]\nlambert = {lambert}\n{extra_material}\n\
         [[surfaces]]\ntype = \"box\"\nmin = [0,0,0]\nmax = [1,1,1]\nmaterial = \"w\"\n\
         [[detectors]]\nname = \"c\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0.5,0.5,0]]\n"
    )
}

/// F_ij = K_ij(0,0)/ρ_d from the assembled system A = I − K (column-major).
fn form_factors(s: &Scene) -> (usize, Vec<f64>) {
    let sys = assemble(s, Polarization::Scalar, &Accuracy::default());
    let np = sys.patches();
    let a = sys.dense().expect("the assembled system is dense");
    let mut f = vec![0.0; np * np];
    for i in 0..np {
        for j in 0..np {
            if i != j {
                f[i * np + j] = -a[(4 * i, 4 * j)];
            }
        }
    }
    (np, f)
}

// The assembly's quadrature error per pair is ~1e-6 relative (form_factors.rs shows
// 1e-6..6e-5 on the ORACLES.md cases, the worst for touching elongated rectangles), so
// row sums of a closed box must be 1 within 1e-4.
#[test]
fn closure_of_a_closed_box_at_two_mesh_levels() {
    for div in [4, 8] {
        let s = scene(&closed_box(div, 1.0, "exitance = 1.0"), &[]);
        let (np, f) = form_factors(&s);
        let worst = (0..np)
            .map(|i| (f[i * np..(i + 1) * np].iter().sum::<f64>() - 1.0).abs())
            .fold(0.0, f64::max);
        println!("divisions {div}: {np} patches, worst |Σ_j F_ij − 1| = {worst:.2e}");
        assert!(worst < 1e-4, "closure off by {worst}");
    }
}

#[test]
fn reciprocity() {
    let s = scene(&closed_box(4, 1.0, "exitance = 1.0"), &[]);
    let (np, f) = form_factors(&s);
    let mut worst: f64 = 0.0;
    for i in 0..np {
        for j in 0..np {
            let (ai, aj) = (s.patches[i].area, s.patches[j].area);
            let d = (ai * f[i * np + j] - aj * f[j * np + i]).abs();
            worst = worst.max(d / (ai * f[i * np + j]).max(1e-300).max(aj * f[j * np + i]));
        }
    }
    println!("worst relative reciprocity defect {worst:.2e}");
    // Same quadrature error budget as closure (1e-6 typical per pair, 1e-4 bound).
    assert!(worst < 1e-4);
}

#[test]
fn furnace() {
    // Every surface emits M and reflects ρ: B = M/(1 − ρ) everywhere.
    let (m, rho) = (2.0, 0.6);
    let s = scene(&closed_box(4, rho, &format!("exitance = {m}")), &[]);
    let sol = solve(&s, &Options::default()).unwrap();
    let want = m / (1.0 - rho);
    for b in &sol.radiosity {
        // Closure error 1e-5 amplified by 1/(1 − ρ) = 2.5: 1e-4 relative.
        assert!((b[0] - want).abs() < 1e-4 * want, "B = {} vs {want}", b[0]);
        assert_eq!((b[1], b[2], b[3]), (0.0, 0.0, 0.0));
    }
}

#[test]
fn closed_box_average_illuminance() {
    // Φ/(S_T(1 − ρ)): paper room, ρ = 0.5, Φ = 1, S_T = 6.
    let s = paper(&["mesh.divisions=6"]);
    let sol = solve(&s, &Options::default()).unwrap();
    let rho = 0.5;
    let total: f64 = s
        .patches
        .iter()
        .zip(&sol.radiosity)
        .map(|(p, b)| p.area * b[0] / rho)
        .sum();
    let avg = total / s.total_area();
    let want = 1.0 / (6.0 * (1.0 - rho));
    println!("area-averaged illuminance {avg:.7} vs {want:.7}");
    // Energy conservation of the discrete system holds to the closure and luminaire
    // quadrature errors (≤ 1e-5), amplified by 1/(1 − ρ): 1e-4 relative.
    assert!((avg - want).abs() < 1e-4 * want);
}

#[test]
fn lambertian_walls_reduce_to_classical_radiosity() {
    let s = paper(&["mesh.divisions=6"]);
    let pol = solve(&s, &Options::default()).unwrap();
    let sca = solve(
        &s,
        &Options {
            polarization: polarad::optics::Polarization::Scalar,
            ..Default::default()
        },
    )
    .unwrap();
    for (p, q) in pol.radiosity.iter().zip(&sca.radiosity) {
        assert_eq!((p[1], p[2], p[3]), (0.0, 0.0, 0.0));
        assert!((p[0] - q[0]).abs() <= 1e-12 * q[0]);
    }
    for (p, q) in pol.detectors.iter().zip(&sca.detectors) {
        assert_eq!((p[1], p[2], p[3]), (0.0, 0.0, 0.0));
        // Both modes integrate at the same points: equal to rounding.
        assert!((p[0] - q[0]).abs() <= 1e-12 * q[0], "{} vs {}", p[0], q[0]);
    }
    // The floor centre: direct part from ORACLES.md (0.317516) plus interreflection.
    let centre = s
        .detectors
        .iter()
        .position(|d| (d.position - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12)
        .unwrap();
    assert!(pol.detectors[centre][0] > 0.317516);
}

#[test]
fn direct_illuminance_of_the_paper_luminaire() {
    // ORACLES.md: E = 1/(π(0.05² + 1)) = 0.317516 below the disk, with black walls.
    let s = paper(&["materials.wall.lambert=0.0"]);
    let sol = solve(&s, &Options::default()).unwrap();
    let centre = s
        .detectors
        .iter()
        .position(|d| (d.position - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12)
        .unwrap();
    let want = 1.0 / (PI * (0.05f64.powi(2) + 1.0));
    assert!(
        (sol.detectors[centre][0] - want).abs() < 1e-5 * want,
        "{} vs {want}",
        sol.detectors[centre][0]
    );
}

#[test]
fn conductor_walls_make_circular_polarization_dielectric_do_not() {
    let cond = paper(&[
        "mesh.divisions=4",
        "materials.wall.fresnel_fraction=1.0",
        "materials.wall.ior=[0.2, 3.0]",
    ]);
    let sol = solve(&cond, &Options::default()).unwrap();
    let vmax = sol
        .detectors
        .iter()
        .map(|e| (e[3] / e[0]).abs())
        .fold(0.0, f64::max);
    println!("conductor: largest |V|/I at a detector {vmax:.3e}");
    assert!(vmax > 1e-4, "no circular polarization from conductor walls");
    let diel = paper(&["mesh.divisions=4", "materials.wall.fresnel_fraction=1.0"]);
    let sol = solve(&diel, &Options::default()).unwrap();
    for e in sol.detectors.iter().chain(&sol.radiosity) {
        assert_eq!(e[3], 0.0);
    }
    // ...but they do polarize linearly.
    assert!(sol.detectors.iter().any(|e| e[1].abs() > 1e-6 * e[0]));
}

#[test]
fn solvers_agree_on_the_paper_room() {
    let s = paper(&["mesh.divisions=6", "materials.wall.fresnel_fraction=0.5"]);
    let sys = assemble(&s, Polarization::Polarized, &Accuracy::default());
    let solve = |kind, tol| solvers::solve(sys.operator(), sys.rhs(), kind, tol, &Silent);
    let reference = solve(SolverKind::Lu, 1e-13).unwrap();
    for kind in SolverKind::ALL {
        let r = solve(kind, 1e-10).unwrap_or_else(|e| panic!("{}: {e}", kind.name()));
        let scale = reference.x.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let worst =
            r.x.iter()
                .zip(&reference.x)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                / scale;
        println!(
            "{}: {} iterations, residual {:.1e}, max relative difference to LU {worst:.1e}",
            kind.name(),
            r.iterations,
            r.residual
        );
        // Residual 1e-10 with a condition number ≲ 1/(1 − ρ) = 2: differences ≲ 2e-10.
        assert!(worst < 1e-9, "{} differs from LU by {worst}", kind.name());
        assert!(r.residual <= 1e-10);
    }
}

/// Howell B-3: point to a parallel a × b rectangle at height c, normal through a corner.
fn corner_factor(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
        + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan())
        / (2.0 * PI)
}

#[test]
fn partly_occluded_source() {
    // A unit square source at z = 1 over a detector at the origin; an opaque plate at
    // z = 0.5 covering x < 0.1 hides the source's part x < 0.2 from the detector.
    let text = "[materials.black]\nlambert = 0.0\n\
        [[surfaces]]\nname = \"plate\"\ntype = \"quad\"\norigin = [-2.0, -2.0, 0.5]\nedge1 = [2.1, 0.0, 0.0]\nedge2 = [0.0, 4.0, 0.0]\nmaterial = \"black\"\n\
        [[luminaires]]\ntype = \"rectangle\"\norigin = [-0.5, -0.5, 1.0]\nedge1 = [0.0, 1.0, 0.0]\nedge2 = [1.0, 0.0, 0.0]\nflux = 1.0\n\
        [[detectors]]\nname = \"d\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0,0,0]]\n";
    let s = scene(text, &[]);
    let d = &s.detectors[0];
    let recv = SurfacePoint {
        position: d.position,
        normal: d.normal,
        tangent: d.tangent,
        on: &d.on_parts,
    };
    let l = &s.luminaires[0];
    let src = Source {
        region: l.region,
        normal: l.normal,
        tangent: l.tangent,
        on: &l.on_parts,
        unpolarized: false,
    };
    let f = point_from_source(
        &recv,
        Response::Detector,
        Polarization::Scalar,
        &src,
        &s.geometry,
        true,
        &Accuracy::default(),
    )[(0, 0)];
    // Visible part: x ∈ [0.2, 0.5], y ∈ [−0.5, 0.5] = 2 × (corner 0.5×0.5 − corner 0.2×0.5).
    let want = 2.0 * (corner_factor(0.5, 0.5, 1.0) - corner_factor(0.2, 0.5, 1.0));
    let rel = (f - want).abs() / want;
    println!("occluded point factor {f:.6} vs {want:.6}: relative error {rel:.1e}");
    // Error estimate: cells crossed by the shadow edge are split to depth 9, so the
    // misjudged area is ≲ edge length × cell size = 1 × 2⁻⁹ ≈ 2e-3 of the unit source,
    // half of it wrong on average: ~1e-3 of F. 3e-3 relative leaves a margin.
    assert!(rel < 3e-3);
    // And the occlusion really is there: the unoccluded value is much larger.
    assert!(f < 0.8 * 4.0 * corner_factor(0.5, 0.5, 1.0));
}

/// A thin strip (a table leg seen side on) between a detector and a distant source can
/// cast a shadow that falls between the points at which the source's visibility is tested
/// (a far source is integrated whole, tested at its corners and Gauss points): it is then
/// taken as fully seen, and the light the strip blocks is counted. Here the unit source
/// x ∈ [1.5, 2.5] at height 4 is tested at x = 1.5, 1.613, 2, 2.387, 2.5, and the strip's
/// shadow on it is x ∈ [2.05, 2.3]; the shadow probe (`Accuracy::shadow_probe`, a 5 × 5
/// grid) sees it.
#[test]
fn a_narrow_shadow_between_the_test_points_is_found() {
    let text = "[materials.black]\nlambert = 0.0\n\
        [[surfaces]]\nname = \"strip\"\ntype = \"quad\"\norigin = [0.25625, -2.0, 0.5]\nedge1 = [0.03125, 0.0, 0.0]\nedge2 = [0.0, 4.0, 0.0]\nmaterial = \"black\"\n\
        [[luminaires]]\ntype = \"rectangle\"\norigin = [1.5, -0.5, 4.0]\nedge1 = [0.0, 1.0, 0.0]\nedge2 = [1.0, 0.0, 0.0]\nflux = 1.0\n\
        [[detectors]]\nname = \"d\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0,0,0]]\n";
    let s = scene(text, &[]);
    let d = &s.detectors[0];
    let recv = SurfacePoint {
        position: d.position,
        normal: d.normal,
        tangent: d.tangent,
        on: &d.on_parts,
    };
    let l = &s.luminaires[0];
    // The luminaire's region as a patch source (patch sources get no forced split).
    let src = Source {
        region: l.region,
        normal: l.normal,
        tangent: l.tangent,
        on: &l.on_parts,
        unpolarized: false,
    };
    let factor = |acc: &Accuracy| {
        point_from_source(
            &recv,
            Response::Detector,
            Polarization::Scalar,
            &src,
            &s.geometry,
            true,
            acc,
        )[(0, 0)]
    };
    let f = factor(&Accuracy::default());
    let unprobed = factor(&Accuracy {
        shadow_probe: 0,
        ..Accuracy::default()
    });
    // Visible: the source x ∈ [1.5, 2.5], y ∈ [−0.5, 0.5] less the band x ∈ [2.05, 2.3].
    let strip = |a: f64, b: f64| 2.0 * (corner_factor(b, 0.5, 4.0) - corner_factor(a, 0.5, 4.0));
    let whole = strip(1.5, 2.5);
    let want = whole - strip(2.05, 2.3);
    let rel = (f - want).abs() / want;
    println!(
        "strip: point factor {f:.6e} (without the probe {unprobed:.6e}, unoccluded {whole:.6e}) vs {want:.6e}: relative error {rel:.1e}"
    );
    // Error estimate: as in `partly_occluded_source`, each of the two shadow edges leaves
    // ≲ 1 × 2⁻⁹ of the unit source misjudged (cells split to depth 9), half of it wrong on
    // average: ~1e-3 of F per edge; 5e-3 leaves a margin. The strip hides 23% of the source.
    assert!(rel < 5e-3);
    // The case is the one the probe is for: without it the shadow is missed.
    assert!((unprobed - whole).abs() < 1e-3 * whole);
}

/// Boxes standing on the floor and on each other (tests/fixtures/stacked_boxes.toml): the
/// floor under box a, a's top under box b and b's bottom on a's top are covered, and Θ = 0
/// at the covered points (eq. 52). Every exposed point sees a closed enclosure, so the row
/// sum Σ_j F_ij of patch i is its exposed fraction A_exposed,i / A_i (and 0 for a's bottom,
/// which faces out of the room). A Gauss rule over the whole patch instead counts the
/// covered part by whichever of its points fall there — what made the dense solve
/// disagree with patch-mode Monte Carlo, which samples the whole patch, in the furniture
/// room.
#[test]
fn closure_of_partly_covered_patches_is_their_exposed_fraction() {
    let s = scene(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/stacked_boxes.toml"
        ))
        .unwrap(),
        &[],
    );
    let rho = s.materials[0].lambert;
    // Shadow edges split to depth 3 only: the default 9 takes minutes here.
    let acc = Accuracy {
        max_shadow_depth: 3,
        ..Accuracy::default()
    };
    let sys = assemble(&s, Polarization::Scalar, &acc);
    let a = sys.dense().expect("the assembled system is dense");
    let np = sys.patches();
    let row = |i: usize| {
        (0..np)
            .filter(|&j| j != i)
            .map(|j| -a[(4 * i, 4 * j)])
            .sum::<f64>()
            / rho
    };
    // Footprints (x0, x1, y0, y1) of the covers.
    let (a_top, b_bottom) = ((0.1, 0.4, 0.1, 0.4), (0.25, 0.55, 0.2, 0.35));
    let overlap = |(x0, x1, y0, y1): (f64, f64, f64, f64), lo: DVec3, hi: DVec3| {
        (x1.min(hi.x) - x0.max(lo.x)).max(0.0) * (y1.min(hi.y) - y0.max(lo.y)).max(0.0)
    };
    let (mut covered, mut uncovered) = (Vec::new(), Vec::new());
    for (i, p) in s.patches.iter().enumerate() {
        let (b0, b1) = p.region.bounds();
        let at = |z: f64| (b1.z - b0.z).abs() < 1e-12 && (b0.z - z).abs() < 1e-12;
        let up = p.normal.z > 0.0;
        let hidden = match (at(0.0), at(0.3), up) {
            (true, _, true) => overlap(a_top, b0, b1), // the floor under a
            (true, _, false) => p.area,                // a's bottom: faces out
            (_, true, true) => overlap(b_bottom, b0, b1), // a's top under b
            (_, true, false) => overlap(a_top, b0, b1), // b's bottom on a
            _ => 0.0,
        };
        let want = 1.0 - hidden / p.area;
        println!(
            "patch {i:2} {:12} row sum {:.6}, exposed fraction {want:.6}",
            s.parts[p.part].name,
            row(i)
        );
        if hidden == 0.0 {
            uncovered.push((row(i) - 1.0).abs());
        } else {
            covered.push((i, row(i), want));
        }
    }
    // Error estimate: the same rules on the uncovered patches of this scene, whose row
    // sums are exactly 1, show the quadrature error here (shadow edges of the boxes cut
    // at depth 3, and not refined at all on the receiving side); twice their largest
    // error is allowed.
    let err = uncovered.iter().cloned().fold(0.0, f64::max);
    let tol = 2.0 * err + 1e-4;
    println!("largest error of the uncovered rows {err:.2e}: tolerance {tol:.2e}");
    assert!(
        covered.len() >= 4,
        "the fixture must cover parts of some patches"
    );
    for (i, got, want) in covered {
        assert!(
            (got - want).abs() <= tol,
            "patch {i}: row sum {got:.6}, exposed fraction {want:.6}"
        );
    }
}

/// Icosphere of radius 1 (normals inward) written as OBJ; returns the path.
fn icosphere_obj(level: usize, dir: &Path) -> std::path::PathBuf {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut cache = std::collections::HashMap::new();
        let mut mid = |a: usize, b: usize, v: &mut Vec<DVec3>| -> usize {
            *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a] + v[b]) * 0.5).normalize());
                v.len() - 1
            })
        };
        let mut nf = Vec::new();
        for [a, b, c] in f {
            let (ab, bc, ca) = (mid(a, b, &mut v), mid(b, c, &mut v), mid(c, a, &mut v));
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    let mut s = String::new();
    for p in &v {
        s += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for [a, b, c] in &f {
        // Reversed winding: normals point to the centre.
        s += &format!("f {} {} {}\n", a + 1, c + 1, b + 1);
    }
    let path = dir.join(format!("icosphere{level}.obj"));
    std::fs::write(&path, s).unwrap();
    path
}

#[test]
fn meshed_sphere_approaches_the_integrating_sphere() {
    // R = 1, ρ = 0.8, Φ = 1000: indirect illuminance ρΦ/(4πR²(1 − ρ)) = 318.31 everywhere.
    let dir = common::empty_dir("sphere");
    let want = 0.8 * 1000.0 / (4.0 * PI * 0.2);
    let mut errors = Vec::new();
    for level in [1, 2] {
        let obj = icosphere_obj(level, &dir);
        let text = format!(
            "[materials.w]\nlambert = 0.8\n[[surfaces]]\ntype = \"mesh\"\nfile = \"{}\"\nmaterial = \"w\"\n\
             [[luminaires]]\ntype = \"disk\"\ncenter = [0,0,0]\nnormal = [0,0,-1]\nradius = 0.05\nflux = 1000\n\
             [[detectors]]\nname = \"d\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0,0,-0.5]]\n",
            obj.display()
        );
        let s = scene(&text, &[]);
        let sol = solve(&s, &Options::default()).unwrap();
        let b_lum = polarad::radiosity::source_term(&s, Polarization::Scalar, &Accuracy::default());
        // Indirect illuminance of patch i: (B_i − B_lum,i)/ρ; its area average.
        let total: f64 = s
            .patches
            .iter()
            .enumerate()
            .map(|(i, p)| p.area * (sol.radiosity[i][0] - b_lum[4 * i]) / 0.8)
            .sum();
        let avg = total / s.total_area();
        let spread = s
            .patches
            .iter()
            .enumerate()
            .map(|(i, _)| ((sol.radiosity[i][0] - b_lum[4 * i]) / 0.8 - avg).abs())
            .fold(0.0, f64::max);
        let err = (avg - want).abs() / want;
        println!("level {level}: {} triangles, indirect {avg:.3} lx vs {want:.3} (relative error {err:.2e}), spread {spread:.3}", s.patches.len());
        errors.push(err);
    }
    let _ = std::fs::remove_dir_all(&dir);
    // The inscribed polyhedron converges to the sphere: the error must fall with refinement.
    assert!(errors[1] < errors[0], "{errors:?}");
    assert!(errors[1] < 0.05, "{errors:?}");
}

/// docs/model.md eq. 65: the block integral out of a source marked `unpolarized` is the
/// first column of the full block, the other columns left zero; here for Fresnel walls
/// (a = 0.5) of the paper room, between patches of two walls at right angles (whose frame
/// rotations are far from the identity) and of facing walls, with and without the
/// visibility test. Tolerance 1e-13 relative: both integrals visit the same cells and
/// points (the pole splits do not depend on the mode) and sum the same products, the
/// full block's first column adding only the zero products of its rotation entries.
#[test]
fn first_column_integral_is_the_full_blocks_first_column() {
    use polarad::radiosity::assembly::{region_from_source, Receiver};
    let s = paper(&["materials.wall.fresnel_fraction=0.5", "mesh.divisions=4"]);
    let material = &s.materials[s.patches[0].material];
    assert!(!material.is_depolarizing());
    let acc = Accuracy::default();
    let mut tested = 0;
    let mut off_column = 0.0f64;
    for (i, j) in [(0usize, 20usize), (0, 37), (5, 60), (17, 90)] {
        let (pi, pj) = (&s.patches[i], &s.patches[j]);
        if pi.part == pj.part {
            continue;
        }
        let (on_i, on_j) = ([pi.part], [pj.part]);
        let recv = Receiver {
            region: pi.region,
            normal: pi.normal,
            tangent: pi.tangent,
            on: &on_i,
            material,
        };
        for check in [false, true] {
            let full_src = Source::patch(pj, &on_j);
            let col_src = Source {
                unpolarized: true,
                ..full_src
            };
            let full = region_from_source(
                &recv,
                Polarization::Polarized,
                &full_src,
                &s.geometry,
                check,
                &acc,
            );
            let col = region_from_source(
                &recv,
                Polarization::Polarized,
                &col_src,
                &s.geometry,
                check,
                &acc,
            );
            if full[(0, 0)] == 0.0 {
                continue;
            }
            for r in 0..4 {
                assert!(
                    (col[(r, 0)] - full[(r, 0)]).abs() <= 1e-13 * full[(0, 0)],
                    "patches {i} <- {j}, row {r}: {} vs {}",
                    col[(r, 0)],
                    full[(r, 0)]
                );
                for c in 1..4 {
                    assert_eq!(col[(r, c)], 0.0);
                    off_column = off_column.max(full[(r, c)].abs() / full[(0, 0)]);
                }
            }
            assert!(full[(1, 0)].abs() > 1e-4 * full[(0, 0)], "{full}");
            tested += 1;
        }
    }
    assert!(tested >= 6, "only {tested} pairs");
    // The full blocks do carry Q and U columns: leaving them out is only right for an
    // unpolarized source.
    assert!(off_column > 1e-3, "largest off-column entry {off_column}");
}
