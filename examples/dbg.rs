use polarad::scene::Scene;
use std::path::Path;
fn main() {
    let text = "[materials.black]\nlambert = 0.0\n\
        [[surfaces]]\nname = \"plate\"\ntype = \"quad\"\norigin = [-2.0, -2.0, 0.5]\nedge1 = [2.1, 0.0, 0.0]\nedge2 = [0.0, 4.0, 0.0]\nmaterial = \"black\"\n\
        [[luminaires]]\ntype = \"rectangle\"\norigin = [-0.5, -0.5, 1.0]\nedge1 = [0.0, 1.0, 0.0]\nedge2 = [1.0, 0.0, 0.0]\nflux = 1.0\n\
        [[detectors]]\nname = \"d\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0,0,0]]\n";
    let s = Scene::from_str(text, Path::new("x.toml"), &[]).unwrap();
    for (x, y) in [(-0.4, 0.1), (0.0, -0.3), (0.15, -0.45), (0.19, 0.45), (0.12, -0.1), (0.17, 0.3), (0.11, 0.0)] {
        let q = glam::DVec3::new(x, y, 1.0);
        println!("x={x} y={y}: visible {}", s.geometry.visible(glam::DVec3::ZERO, &[], q, &[]));
    }
    println!("{:?}", s.parts[0].region);
    let n = 400;
    let (mut tot, mut bad) = (0.0, 0);
    for i in 0..n { for j in 0..n {
        let x = -0.5 + (i as f64 + 0.5) / n as f64; let y = -0.5 + (j as f64 + 0.5) / n as f64;
        let q = glam::DVec3::new(x, y, 1.0);
        let v = s.geometry.visible(glam::DVec3::ZERO, &[], q, &[]);
        if v != (x >= 0.2) { bad += 1; if bad < 5 { println!("mismatch at {x} {y}: {v}"); } }
        if v { tot += 1.0 / (std::f64::consts::PI * (x*x + y*y + 1.0).powi(2)); }
    }}
    println!("brute {} bad {bad}", tot / (n * n) as f64);
    use polarad::assembly::*;
    let d = &s.detectors[0];
    let recv = polarad::transport::SurfacePoint { position: d.position, normal: d.normal, tangent: d.tangent, on: &d.on_parts };
    let l = &s.luminaires[0];
    println!("on_parts det {:?} lum {:?}", d.on_parts, l.on_parts);
    let src = Source { region: l.region, normal: l.normal, tangent: l.tangent, on: &l.on_parts };
    for (chk, depth) in [(false, 9), (true, 0), (true, 3), (true, 9), (true, 12)] {
        let mut acc = Accuracy::default();
        acc.max_shadow_depth = depth;
        let f = point_from_source(&recv, Response::Detector, true, &src, &s.geometry, chk, &acc)[(0, 0)];
        println!("check {chk} depth {depth}: {f}");
    }
}
#[allow(dead_code)]
fn unused() {}
