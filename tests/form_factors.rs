//! Form factors and illuminances against the closed forms of ORACLES.md
//! (Howell, "A Catalog of Radiation Heat Transfer Configuration Factors").

use glam::DVec3;
use polarad::geom::bvh::Geometry;
use polarad::geom::region::{disk, Region};
use polarad::optics::material::Material;
use polarad::optics::Polarization;
use polarad::radiosity::assembly::{
    point_from_source, region_from_source, Accuracy, Receiver, Response, Source,
};
use polarad::transport::SurfacePoint;

fn white() -> Material {
    Material::new("white", 1.0, 0.0, 1.5, 0.0)
}

fn quad(o: [f64; 3], e1: [f64; 3], e2: [f64; 3]) -> Region {
    Region::Parallelogram {
        origin: DVec3::from_array(o),
        e1: DVec3::from_array(e1),
        e2: DVec3::from_array(e2),
    }
}

/// Patch-to-patch form factor F_{recv→src} = K(0,0) for a white (ρ_d = 1) receiver.
fn form_factor(recv: Region, src: Region) -> f64 {
    form_factor_by(recv, src, Polarization::Scalar, &Accuracy::default())
}

/// [`form_factor`] in the given transport mode, by the given rules.
fn form_factor_by(recv: Region, src: Region, polarization: Polarization, acc: &Accuracy) -> f64 {
    let geom = Geometry::build(&[]);
    let m = white();
    let r = Receiver {
        region: recv,
        normal: recv.normal(),
        tangent: recv.tangent(),
        on: &[],
        material: &m,
    };
    let s = Source {
        region: src,
        normal: src.normal(),
        tangent: src.tangent(),
        on: &[],
        unpolarized: false,
    };
    region_from_source(&r, polarization, &s, &geom, false, acc)[(0, 0)]
}

/// Point-to-region form factor at a detector point with normal n.
fn point_factor(p: DVec3, n: DVec3, src: Region) -> f64 {
    let geom = Geometry::build(&[]);
    let recv = SurfacePoint {
        position: p,
        normal: n,
        tangent: polarad::optics::frames::any_perpendicular(n),
        on: &[],
    };
    let s = Source {
        region: src,
        normal: src.normal(),
        tangent: src.tangent(),
        on: &[],
        unpolarized: false,
    };
    point_from_source(
        &recv,
        Response::Detector,
        Polarization::Scalar,
        &s,
        &geom,
        false,
        &Accuracy::default(),
    )[(0, 0)]
}

// The quadrature error estimate behind this tolerance: each adaptive piece is
// integrated with a Gauss rule whose error is ≲ (size/distance)^(2n) ≈ 1e-6 of the piece,
// so 1e-4 relative leaves two orders of margin; the closed forms are given to 6 digits.
const REL_TOL: f64 = 1e-4;

fn check(name: &str, got: f64, want: f64) {
    let rel = (got - want).abs() / want;
    println!("{name}: got {got:.7}, want {want:.6}, relative error {rel:.2e}");
    assert!(
        rel < REL_TOL,
        "{name}: got {got}, want {want} (relative error {rel:.2e})"
    );
}

#[test]
fn c14_touching_unit_squares() {
    // Floor z=0 (normal +z) and wall x=0 (normal +x) sharing the edge along y.
    let floor = quad([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let wall = quad([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
    check("C-14 unit squares", form_factor(floor, wall), 0.200044);
}

/// The hierarchical links' rules, whose near-field cells are integrated in closed form
/// (docs/model.md eq. 67), and the default rules with that switch on: the touching pairs
/// they were slowest on. The closed form leaves only the receiver-side rule's error
/// (depth 1, order 4 by the shared edge), well inside REL_TOL.
#[test]
fn c14_touching_with_the_closed_form_near_field() {
    let floor = quad([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let wall = quad([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
    let links = polarad::radiosity::hierarchy::HierOptions::default_link_accuracy();
    assert!(links.closed_form_near_field);
    check(
        "C-14 unit squares, link rules",
        form_factor_by(floor, wall, Polarization::Polarized, &links),
        0.200044,
    );
    let closed = Accuracy {
        closed_form_near_field: true,
        ..Accuracy::default()
    };
    check(
        "C-14 unit squares, default rules",
        form_factor_by(floor, wall, Polarization::Polarized, &closed),
        0.200044,
    );
    // The 2 × 1 receiver's own rule (depth 1 by the edge in the link rules) is 1e-3 off
    // the catalogue; the closed form reproduces the same rule's adaptive source integral.
    let floor2 = quad([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let adaptive = Accuracy {
        closed_form_near_field: false,
        ..links
    };
    check(
        "C-14 l=1 w=2 h=1, link rules vs adaptive",
        form_factor_by(floor2, wall, Polarization::Polarized, &links),
        form_factor_by(floor2, wall, Polarization::Polarized, &adaptive),
    );
    let tri = Region::Triangle {
        v0: DVec3::ZERO,
        e1: DVec3::new(1.0, 0.0, 0.0),
        e2: DVec3::new(0.0, 1.0, 0.0),
    };
    // A triangle touching the wall along its leg.
    check(
        "triangle against a wall, link rules vs adaptive",
        form_factor_by(tri, wall, Polarization::Polarized, &links),
        form_factor_by(tri, wall, Polarization::Polarized, &adaptive),
    );
}

#[test]
fn c14_touching_rectangles() {
    // l = 1 (shared edge along y), receiver width w = 2, other width h = 1.
    let floor = quad([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let wall = quad([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
    check("C-14 l=1 w=2 h=1", form_factor(floor, wall), 0.116426);
}

#[test]
fn c11_opposed_rectangles() {
    let floor = quad([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let ceil = quad([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]);
    check("C-11 unit cube faces", form_factor(floor, ceil), 0.199825);
    let floor2 = quad([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let ceil2 = quad([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]);
    check("C-11 2x1 at 1", form_factor(floor2, ceil2), 0.285875);
}

#[test]
fn c40_c41_coaxial_disks() {
    let d1 = disk(DVec3::ZERO, DVec3::Z, 1.0, DVec3::X);
    let d2 = disk(DVec3::new(0.0, 0.0, 1.0), -DVec3::Z, 1.0, DVec3::X);
    check("C-40 r=a", form_factor(d1, d2), 0.381966);
    let d3 = disk(DVec3::new(0.0, 0.0, 1.0), -DVec3::Z, 2.0, DVec3::X);
    check("C-41 F12", form_factor(d1, d3), 0.763932);
    check("C-41 F21", form_factor(d3, d1), 0.190983);
}

#[test]
fn point_to_disk_and_rectangle() {
    let down = -DVec3::Z;
    let d = disk(DVec3::new(0.0, 0.0, 2.0), down, 1.0, DVec3::X);
    check("B-12 h=2 r=1", point_factor(DVec3::ZERO, DVec3::Z, d), 0.2);
    let d = disk(DVec3::new(1.0, 0.0, 1.0), down, 1.0, DVec3::X);
    check(
        "offset disk h=r=a=1",
        point_factor(DVec3::ZERO, DVec3::Z, d),
        0.276393,
    );
    let d = disk(DVec3::new(1.5, 0.0, 2.0), down, 1.0, DVec3::X);
    check(
        "offset disk h=2 r=1 a=1.5",
        point_factor(DVec3::ZERO, DVec3::Z, d),
        0.102284,
    );
    let r = quad([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]);
    check(
        "B-3 a=b=c=1",
        point_factor(DVec3::ZERO, DVec3::Z, r),
        0.138532,
    );
    let r = quad([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]);
    check(
        "B-3 a=2 b=c=1",
        point_factor(DVec3::ZERO, DVec3::Z, r),
        0.167375,
    );
}

#[test]
fn illuminance_from_lambertian_sources() {
    // E = π L F (exitance M = π L).
    let l = 1000.0;
    let d = disk(DVec3::new(0.0, 0.0, 2.0), -DVec3::Z, 1.0, DVec3::X);
    let e = std::f64::consts::PI * l * point_factor(DVec3::ZERO, DVec3::Z, d);
    check("disk L=1000 r=1 h=2", e, 628.32);
    let sq = quad([-0.5, -0.5, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]);
    let e = std::f64::consts::PI * l * point_factor(DVec3::ZERO, DVec3::Z, sq);
    check("square side 1 L=1000 h=1", e, 752.27);
}
