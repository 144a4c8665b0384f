//! Assembly and each linear solver on the paper room at two mesh sizes.
use criterion::{criterion_group, criterion_main, Criterion};
use polarad::progress::Silent;
use polarad::radiosity::assemble;
use polarad::radiosity::assembly::Accuracy;
use polarad::radiosity::solvers::{self, SolverKind};
use polarad::scene::Scene;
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
            "materials.wall.fresnel_fraction=0.5".into(),
        ],
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("paper_room");
    g.sample_size(10);
    for div in [6, 12] {
        let scene = paper(div);
        g.bench_function(format!("assembly/{div}div"), |b| {
            b.iter(|| {
                assemble(
                    &scene,
                    polarad::optics::Polarization::Polarized,
                    &Accuracy::default(),
                )
            })
        });
        let sys = assemble(
            &scene,
            polarad::optics::Polarization::Polarized,
            &Accuracy::default(),
        );
        for kind in SolverKind::ALL {
            g.bench_function(format!("solve/{}/{div}div", kind.name()), |b| {
                b.iter(|| solvers::solve(sys.operator(), sys.rhs(), kind, 1e-10, &Silent).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
