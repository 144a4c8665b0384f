//! Monte Carlo throughput on the seed paper's room (scenes/paper_room.toml):
//! walks/s with all 411 detectors and with the 11-point floor line only, on one and two
//! threads. Collisions/s and local estimates/s of one longer run are printed first.
//!
//! `adjoint_paths`: the adjoint estimator on the floor line at a = 0 and a = 0.6, on one
//! and two threads: detector-walks/s (one per detector per walk: its direct term, the
//! stratified first segments of eq. 54 and one continued path) and surface vertices/s
//! (printed first from one longer run, wall clock and per CPU second; criterion then
//! times detector-walks).
//! `kernel_ratio`: the forward local estimate's throughput as a ratio to a fixed plain
//! loop compiled in this bench (`reference_estimates`: the kernel of eq. 20 and the
//! rotation of eq. 8 of fixed point pairs added into a tally, no polarad code), both
//! timed in this process at one thread, best of several interleaved runs: local
//! estimates/s of `mc::run` on the paper room (a = 0 and 0.6) divided by pairs/s of the
//! loop. The machine's speed cancels, so the ratio can be compared across machines
//! and commits (higher is faster).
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

/// Fixed pseudo-random (node, detector) pairs of the reference loop: nodes on the four
/// walls and the ceiling of a unit box, detectors on its floor facing up, as in the
/// paper room (a splitmix-style generator: the same pairs on every machine).
struct RefPairs {
    nodes: Vec<[f64; 6]>,
    dets: Vec<[f64; 3]>,
}

impl RefPairs {
    fn new(nodes: usize, dets: usize) -> Self {
        let mut z = 0x9E37_79B9_7F4A_7C15u64;
        let mut u = move || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((x ^ (x >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let nodes = (0..nodes)
            .map(|i| {
                let (a, b) = (u(), u());
                match i % 5 {
                    0 => [0.0, a, b, 1.0, 0.0, 0.0],
                    1 => [1.0, a, b, -1.0, 0.0, 0.0],
                    2 => [a, 0.0, b, 0.0, 1.0, 0.0],
                    3 => [a, 1.0, b, 0.0, -1.0, 0.0],
                    _ => [a, b, 1.0, 0.0, 0.0, -1.0],
                }
            })
            .collect();
        let dets = (0..dets).map(|_| [u(), u(), 0.0]).collect();
        RefPairs { nodes, dets }
    }
}

/// The reference: for every (node, detector) pair, k = cos·cos / (π r⁴) and the
/// cos 2φ, sin 2φ of the frame rotation from the two cross products (eq. 8), the
/// rotated Stokes vector (1, 0.1, 0.05, 0) times k added into the detector's tally.
/// Plain f64 arithmetic on arrays, nothing of polarad: its speed is the machine's.
/// Returns the pairs evaluated.
fn reference_estimates(p: &RefPairs, acc: &mut [[f64; 4]]) -> u64 {
    let (q1, q2) = (0.1, 0.05);
    for n in &p.nodes {
        for (a, det) in acc.iter_mut().zip(&p.dets) {
            let d = [det[0] - n[0], det[1] - n[1], det[2] - n[2]];
            let cs = n[3] * d[0] + n[4] * d[1] + n[5] * d[2];
            let cr = -d[2];
            if cs <= 0.0 || cr <= 0.0 {
                continue;
            }
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let k = cs * cr / (std::f64::consts::PI * r2 * r2);
            // c1 = n × d, c2 = z × d.
            let c1 = [
                n[4] * d[2] - n[5] * d[1],
                n[5] * d[0] - n[3] * d[2],
                n[3] * d[1] - n[4] * d[0],
            ];
            let c2 = [-d[1], d[0], 0.0];
            let c = (c1[0] * c2[0] + c1[1] * c2[1] + c1[2] * c2[2]) * r2.sqrt();
            let x = [
                c1[1] * c2[2] - c1[2] * c2[1],
                c1[2] * c2[0] - c1[0] * c2[2],
                c1[0] * c2[1] - c1[1] * c2[0],
            ];
            let s = x[0] * d[0] + x[1] * d[1] + x[2] * d[2];
            let inv = 1.0 / (c * c + s * s);
            let (cos2, sin2) = ((c * c - s * s) * inv, 2.0 * c * s * inv);
            a[0] += k;
            a[1] += (cos2 * q1 + sin2 * q2) * k;
            a[2] += (-sin2 * q1 + cos2 * q2) * k;
        }
    }
    (p.nodes.len() * p.dets.len()) as u64
}

/// Forward local estimates/s over the reference loop's pairs/s, at one thread.
fn kernel_ratio(c: &mut Criterion) {
    use std::time::Instant;
    let pairs = RefPairs::new(2000, 411);
    let mut acc = vec![[0.0; 4]; pairs.dets.len()];
    let mut reference = || {
        let t = Instant::now();
        let n = black_box(reference_estimates(black_box(&pairs), &mut acc));
        n as f64 / t.elapsed().as_secs_f64()
    };
    for a in ["0", "0.6"] {
        let scene = paper_room_with(false, &[format!("materials.wall.fresnel_fraction={a}")]);
        let forward = || {
            let r = mc::run(&scene, &opts(20_000, 1)).unwrap();
            r.local_estimates as f64 / r.seconds
        };
        // Best of 5 interleaved runs of each: the least disturbed by other load.
        let (mut best_f, mut best_r) = (0.0f64, 0.0f64);
        for _ in 0..5 {
            best_f = best_f.max(forward());
            for _ in 0..20 {
                best_r = best_r.max(reference());
            }
        }
        eprintln!(
            "kernel_ratio a = {a}: forward local estimates {best_f:.3e}/s, reference loop \
             {best_r:.3e} pairs/s, ratio {:.3}",
            best_f / best_r
        );
    }
    let mut g = c.benchmark_group("reference loop");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(
        (pairs.nodes.len() * pairs.dets.len()) as u64,
    ));
    g.bench_function("pairs", |b| {
        b.iter(|| reference_estimates(black_box(&pairs), &mut acc))
    });
    g.finish();
}

criterion_group!(benches, kernel_ratio, bench, adjoint_paths, visible);
criterion_main!(benches);
