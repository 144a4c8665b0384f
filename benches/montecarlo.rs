//! Monte Carlo throughput on the seed paper's room (scenes/paper_room.toml):
//! walks/s with all 411 detectors and with the 11-point floor line only, on one and two
//! threads. Collisions/s and local estimates/s of one longer run are printed first.
//!
//! `adjoint_paths`: the adjoint estimator on the floor line at a = 0 and a = 0.6, on one
//! and two threads: detector-walks/s (one per detector per walk: its direct term, the
//! stratified first segments of eq. 54 and one continued path) and surface vertices/s
//! (printed first from one longer run, wall clock and per CPU second; criterion then
//! times detector-walks).
//! `visible`: the cost of one visibility test `Geometry::visible` in
//! scenes/furniture_room.toml (16 parts, BVH traversal), between fixed random points on
//! the floor, walls, furniture and the ceiling panel.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::scene::Scene;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

fn paper_room(floor_line_only: bool) -> Scene {
    paper_room_with(floor_line_only, &[])
}

fn paper_room_with(floor_line_only: bool, overrides: &[String]) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml");
    let mut s = Scene::load(&path, overrides).expect("scenes/paper_room.toml");
    if floor_line_only {
        let keep = s.detector_sets[0].range.end;
        s.detectors.truncate(keep);
        s.detector_sets.truncate(1);
    }
    s
}

/// CPU seconds used by this process so far (user + system, from /proc/self/stat), so
/// that per-core rates can be told apart from a busy machine's wall-clock rates.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn opts(walks: u64, threads: usize) -> McOptions {
    McOptions {
        walks,
        seed: 1,
        mode: Mode::Continuous,
        polarization: polarad::optics::Polarization::Polarized,
        threads: Some(threads),
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    for (label, only) in [("411 detectors", false), ("floor line (11)", true)] {
        let scene = paper_room(only);
        for threads in [1, 2] {
            let walks = if only { 2_000_000 } else { 100_000 };
            let c0 = cpu_seconds();
            let r = mc::run(&scene, &opts(walks, threads)).unwrap();
            let cpu = c0
                .zip(cpu_seconds())
                .map(|(a, b)| b - a)
                .unwrap_or(f64::NAN);
            eprintln!(
                "paper_room, {label}, {threads} thread(s): {:.3e} walks/s, {:.3e} collisions/s, {:.3e} local estimates/s \
                 (wall clock); per CPU second: {:.3e} collisions, {:.3e} local estimates",
                r.walks as f64 / r.seconds,
                r.collisions as f64 / r.seconds,
                r.local_estimates as f64 / r.seconds,
                r.collisions as f64 / cpu,
                r.local_estimates as f64 / cpu
            );
        }
        let mut g = c.benchmark_group(format!("mc paper_room {label}"));
        g.sample_size(10).measurement_time(Duration::from_secs(5));
        let walks = if only { 200_000 } else { 20_000 };
        g.throughput(Throughput::Elements(walks));
        for threads in [1, 2] {
            g.bench_function(format!("{threads} thread(s)"), |b| {
                b.iter(|| black_box(mc::run(&scene, &opts(walks, threads)).unwrap()))
            });
        }
        g.finish();
    }
}

/// Adjoint detector-walks per second on the floor line (11 detectors, one each per walk).
fn adjoint_paths(c: &mut Criterion) {
    for a in ["0", "0.6"] {
        let scene = paper_room_with(true, &[format!("materials.wall.fresnel_fraction={a}")]);
        let nd = scene.detectors.len() as u64;
        let adjoint = |walks, threads| McOptions {
            estimator: Estimator::Adjoint,
            ..opts(walks, threads)
        };
        for threads in [1, 2] {
            let walks = 100_000;
            let c0 = cpu_seconds();
            let r = mc::run(&scene, &adjoint(walks, threads)).unwrap();
            let cpu = c0
                .zip(cpu_seconds())
                .map(|(a, b)| b - a)
                .unwrap_or(f64::NAN);
            let paths = (r.walks * nd) as f64;
            eprintln!(
                "adjoint_paths a = {a}, {threads} thread(s): {:.3e} detector-walks/s, {:.3e} vertices/s \
                 ({:.2} vertices per detector-walk; wall clock); per CPU second: {:.3e} detector-walks, {:.3e} vertices",
                paths / r.seconds,
                r.collisions as f64 / r.seconds,
                r.collisions as f64 / paths,
                paths / cpu,
                r.collisions as f64 / cpu
            );
        }
        let mut g = c.benchmark_group(format!("adjoint_paths a={a}"));
        g.sample_size(10).measurement_time(Duration::from_secs(5));
        let walks = 10_000;
        g.throughput(Throughput::Elements(walks * nd));
        for threads in [1, 2] {
            g.bench_function(format!("{threads} thread(s)"), |b| {
                b.iter(|| black_box(mc::run(&scene, &adjoint(walks, threads)).unwrap()))
            });
        }
        g.finish();
    }
}

/// The cost of one `Geometry::visible` in the furniture room: segments between points
/// drawn (fixed seed) on random parts and on the ceiling panel.
fn visible(c: &mut Criterion) {
    use rand::{RngExt, SeedableRng};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/furniture_room.toml");
    let scene = Scene::load(&path, &[]).expect("scenes/furniture_room.toml");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let np = scene.parts.len();
    let lum = &scene.luminaires[0];
    let pairs: Vec<_> = (0..4096)
        .map(|_| {
            let p = rng.random_range(0..np);
            let a = scene.parts[p].region.point(rng.random(), rng.random());
            let b = lum.region.point(rng.random(), rng.random());
            (a, p, b)
        })
        .collect();
    let on: Vec<[usize; 1]> = (0..np).map(|p| [p]).collect();
    let geom = &scene.geometry;
    let seen = pairs
        .iter()
        .filter(|(a, p, b)| geom.visible(*a, &on[*p], *b, &lum.on_parts))
        .count();
    eprintln!(
        "visible: furniture room, {np} parts, {} segments part point → ceiling panel, {seen} unblocked",
        pairs.len()
    );
    let mut g = c.benchmark_group("visible furniture_room");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(pairs.len() as u64));
    g.bench_function("part point to panel", |b| {
        b.iter(|| {
            pairs
                .iter()
                .filter(|(a, p, b)| geom.visible(*a, &on[*p], *b, &lum.on_parts))
                .count()
        })
    });
    g.finish();
}

criterion_group!(benches, bench, adjoint_paths, visible);
criterion_main!(benches);
