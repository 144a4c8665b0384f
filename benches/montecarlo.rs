//! Monte Carlo throughput on the seed paper's room (scenes/paper_room.toml):
//! walks/s with all 411 detectors and with the 11-point floor line only, on one and two
//! threads. Collisions/s and local estimates/s of one longer run are printed first.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use polarad::mc::{self, McOptions, Mode};
use polarad::scene::Scene;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

fn paper_room(floor_line_only: bool) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml");
    let mut s = Scene::load(&path, &[]).expect("scenes/paper_room.toml");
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

criterion_group!(benches, bench);
criterion_main!(benches);
