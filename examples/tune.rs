//! Tuning aid: closure and timing of the assembly for a closed box.
//! THRESH="8,4,2,1" DIV=8 cargo run --release --example tune
use polarad::radiosity::assemble;
use polarad::radiosity::assembly::Accuracy;
use polarad::scene::Scene;
use std::path::Path;

fn main() {
    let div: usize = std::env::var("DIV")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(8);
    let mut acc = Accuracy::default();
    if let Ok(t) = std::env::var("THRESH") {
        let v: Vec<f64> = t.split(',').map(|x| x.parse().unwrap()).collect();
        acc.thresholds = [v[0], v[1], v[2], v[3]];
    }
    if let Ok(d) = std::env::var("LEAF") {
        acc.outer_leaf_order = d.parse().unwrap();
    }
    if let Ok(d) = std::env::var("OUTER") {
        acc.max_outer_depth = d.parse().unwrap();
    }
    let text = format!(
        "[mesh]\ndivisions = {div}\n[materials.w]\nlambert = 1.0\n[[surfaces]]\ntype = \"box\"\nmin = [0,0,0]\nmax = [1,1,1]\nmaterial = \"w\"\n\
         [[luminaires]]\ntype = \"disk\"\ncenter = [0.5,0.5,1]\nnormal = [0,0,-1]\nradius = 0.05\nflux = 1\n\
         [[detectors]]\nname = \"c\"\ntype = \"points\"\nnormal = [0,0,1]\npoints = [[0.5,0.5,0]]\n"
    );
    let scene = Scene::from_str(&text, Path::new("tune.toml"), &[]).unwrap();
    let t0 = std::time::Instant::now();
    let sys = assemble(&scene, polarad::optics::Polarization::Scalar, &acc);
    let dt = t0.elapsed().as_secs_f64();
    let a = sys.dense().expect("the assembled system is dense");
    let n = sys.unknowns();
    let mut worst: f64 = 0.0;
    for i in (0..n).step_by(4) {
        let mut s = 0.0;
        for j in (0..n).step_by(4) {
            if i != j {
                s -= a[(i, j)];
            }
        }
        worst = worst.max((s - 1.0).abs());
    }
    println!(
        "div {div} patches {} assembly {dt:.2} s  worst |row sum - 1| {worst:.2e}",
        n / 4
    );
}
