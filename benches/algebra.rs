//! Micro-benchmarks of the polarization algebra: material matrix and frame rotation.
use criterion::{criterion_group, criterion_main, Criterion};
use glam::DVec3;
use polarad::optics::frames::{meridian_s, rotation_between};
use polarad::optics::material::Material;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let diel = Material::new("d", 0.5, 0.5, 1.5, 0.0);
    let metal = Material::new("m", 0.0, 1.0, 0.2, 3.0);
    c.bench_function("material matrix, dielectric", |b| {
        b.iter(|| diel.reflection_matrix(black_box(0.6)))
    });
    c.bench_function("material matrix, conductor", |b| {
        b.iter(|| metal.reflection_matrix(black_box(0.6)))
    });
    let d = DVec3::new(0.3, -0.2, 0.9).normalize();
    c.bench_function("frame rotation (two meridian frames)", |b| {
        b.iter(|| {
            let x1 = meridian_s(black_box(DVec3::Z), d, DVec3::X);
            let x2 = meridian_s(black_box(DVec3::X), d, DVec3::Y);
            rotation_between(x1, x2, d)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
