//! Cost of the polarized kernel against the intensity-only one (the "polarized kernel" target of docs/performance.md):
//! the dense assembly of the paper room with Fresnel walls (a = 0.6), polarized and
//! `--scalar`, in the same run; one `transfer` call each way; and its parts (the Fresnel
//! entries, the link with its frame rotation).
use criterion::{criterion_group, criterion_main, Criterion};
use glam::DVec3;
use polarad::optics::fresnel;
use polarad::optics::material::Material;
use polarad::optics::Polarization;
use polarad::radiosity::assemble;
use polarad::radiosity::assembly::Accuracy;
use polarad::scene::Scene;
use polarad::transport::{
    intensity_transfer, kernel, link, transfer, Direction, Response, SurfacePoint,
};
use std::hint::black_box;
use std::path::Path;

fn paper(div: usize) -> Scene {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/paper_room.toml"
    ));
    Scene::load(
        path,
        &[
            format!("mesh.divisions={div}"),
            "materials.wall.fresnel_fraction=0.6".into(),
        ],
    )
    .unwrap()
}

/// 256 source points on the wall x = 0 seen from a floor point: varied incidence angles
/// and rotations, so that nothing is constant-folded.
fn points() -> (SurfacePoint<'static>, Vec<SurfacePoint<'static>>) {
    let recv = SurfacePoint {
        position: DVec3::new(0.6, 0.4, 0.0),
        normal: DVec3::Z,
        tangent: DVec3::X,
        on: &[],
    };
    let src = (0..256)
        .map(|i| SurfacePoint {
            position: DVec3::new(0.0, (i % 16) as f64 / 15.0, 0.02 + (i / 16) as f64 / 16.0),
            normal: DVec3::X,
            tangent: DVec3::Y,
            on: &[],
        })
        .collect();
    (recv, src)
}

fn kernels(c: &mut Criterion) {
    let wall = Material::new("wall", 0.5, 0.6, 1.5, 0.0);
    let metal = Material::new("metal", 0.1, 0.9, 0.2, 3.5);
    let (recv, src) = points();
    let links: Vec<_> = src.iter().filter_map(|s| link(&recv, s)).collect();
    let mut g = c.benchmark_group("kernel (256 points)");
    for (name, m) in [("dielectric", &wall), ("conductor", &metal)] {
        for pol in Polarization::ALL {
            g.bench_function(format!("transfer/{name}/{}", pol.name()), |b| {
                b.iter(|| {
                    let mut s = 0.0;
                    for l in &links {
                        s += transfer(Response::Surface(m), pol, Direction::Forward, black_box(l))
                            [(0, 0)];
                    }
                    s
                })
            });
        }
        // What the scalar assembly evaluates: kernel + ρ11, no frames.
        g.bench_function(format!("intensity_transfer/{name}"), |b| {
            b.iter(|| {
                let mut s = 0.0;
                for p in &src {
                    if let Some((k, ci)) = kernel(black_box(&recv), p) {
                        s += intensity_transfer(Response::Surface(m), ci, k);
                    }
                }
                s
            })
        });
        // What the polarized assembly evaluates: link (with rotation) + transfer.
        g.bench_function(format!("link+transfer/{name}"), |b| {
            b.iter(|| {
                let mut s = 0.0;
                for p in &src {
                    if let Some(l) = link(black_box(&recv), p) {
                        s += transfer(
                            Response::Surface(m),
                            Polarization::Polarized,
                            Direction::Forward,
                            &l,
                        )[(0, 0)];
                    }
                }
                s
            })
        });
        g.bench_function(format!("fresnel entries (exact)/{name}"), |b| {
            b.iter(|| {
                let mut s = 0.0;
                for l in &links {
                    s += fresnel::entries(black_box(l.cos_incidence), m.ior_n, m.ior_k).c;
                }
                s
            })
        });
    }
    g.bench_function("link (kernel + rotation)", |b| {
        b.iter(|| {
            let mut s = 0.0;
            for p in &src {
                if let Some(l) = link(black_box(&recv), p) {
                    s += l.rotation.cos2;
                }
            }
            s
        })
    });
    g.finish();
}

fn assembly(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper_room a=0.6 assembly");
    g.sample_size(10);
    let scene = paper(6);
    for pol in Polarization::ALL {
        g.bench_function(format!("6div/{}", pol.name()), |b| {
            b.iter(|| assemble(&scene, pol, &Accuracy::default()))
        });
    }
    g.finish();
}

criterion_group!(benches, kernels, assembly);
criterion_main!(benches);
