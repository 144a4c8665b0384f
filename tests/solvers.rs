//! The solver boundary: every solver against LU on an assembled system, the honest
//! non-convergence and singularity errors, progress and cancellation, the memory
//! refusal, and a matrix-free operator solved without touching any solver.

use nalgebra::{Matrix4, Vector4};
use polarad::error::Error;
use polarad::optics::Polarization;
use polarad::progress::{Progress, Silent};
use polarad::radiosity::assembly::Accuracy;
use polarad::radiosity::solvers::{self, SolverKind, SolverOptions, MAX_ITERATIONS};
use polarad::radiosity::{
    assemble, check_memory, memory_needed, DenseOperator, Operator, Options, System,
};
use polarad::scene::Scene;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

const ITERATIVE: [SolverKind; 7] = [
    SolverKind::Jacobi,
    SolverKind::GaussSeidel,
    SolverKind::Bicgstab,
    SolverKind::Gmres,
    SolverKind::Sor,
    SolverKind::BicgstabBj,
    SolverKind::GmresBj,
];

fn small_paper_room() -> Scene {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/paper_room.toml"
    ));
    Scene::load(
        path,
        &[
            "mesh.divisions=3".to_string(),
            "materials.wall.fresnel_fraction=0.5".to_string(),
        ],
    )
    .unwrap()
}

fn max_rel_diff(x: &[f64], reference: &[f64]) -> f64 {
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    x.iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
        / scale
}

/// Another operator's entries, seen through the gather form only (no block columns, no
/// dense matrix): Gauss–Seidel must take its row form.
struct GatherOnly<'a>(&'a dyn Operator);

impl Operator for GatherOnly<'_> {
    fn name(&self) -> &'static str {
        "gather-only"
    }
    fn nrows(&self) -> usize {
        self.0.nrows()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.0.apply(x, y)
    }
    fn block_diagonal(&self) -> Vec<Matrix4<f64>> {
        self.0.block_diagonal()
    }
    fn block_row_times(&self, i: usize, x: &[f64]) -> Vector4<f64> {
        self.0.block_row_times(i, x)
    }
    fn memory_bytes(&self) -> u64 {
        0
    }
}

#[test]
fn every_solver_agrees_with_lu_on_an_assembled_system() {
    let scene = small_paper_room();
    let sys = assemble(&scene, Polarization::Polarized, &Accuracy::default());
    assert_eq!(sys.unknowns(), 4 * scene.patches.len());
    let op = sys.operator();
    assert_eq!(op.name(), "dense");
    assert_eq!(
        op.memory_bytes(),
        memory_needed(scene.patches.len(), SolverKind::GaussSeidel)
    );
    let reference = solvers::solve(op, sys.rhs(), SolverKind::Lu, 1e-13, &Silent).unwrap();
    for kind in SolverKind::ALL {
        let r = solvers::solve(op, sys.rhs(), kind, 1e-10, &Silent)
            .unwrap_or_else(|e| panic!("{}: {e}", kind.name()));
        let d = max_rel_diff(&r.x, &reference.x);
        println!(
            "{}: {} iterations, residual {:.1e}, difference to LU {d:.1e}",
            kind.name(),
            r.iterations,
            r.residual
        );
        assert!(d < 1e-9, "{} differs from LU by {d}", kind.name());
        assert!(r.residual <= 1e-10);
        assert_eq!(r.residual, sys.relative_residual(&r.x));
        // The history: one entry per iteration plus the start, ending at the true residual.
        let len = if kind == SolverKind::Lu {
            2
        } else {
            r.iterations + 1
        };
        assert_eq!(r.history.len(), len, "{}", kind.name());
        assert_eq!(r.history_seconds.len(), len);
        assert_eq!(*r.history.last().unwrap(), r.residual);
        assert!(r.history_seconds.windows(2).all(|w| w[0] <= w[1]));
    }
    // SOR with ω = 1 is Gauss–Seidel, bit for bit; other ω and m also agree with LU.
    let gs = solvers::solve(op, sys.rhs(), SolverKind::GaussSeidel, 1e-10, &Silent).unwrap();
    let with = |gmres_restart, sor_omega| SolverOptions {
        gmres_restart,
        sor_omega,
    };
    let sor1 = solvers::solve_with_options(
        op,
        sys.rhs(),
        SolverKind::Sor,
        1e-10,
        &with(30, 1.0),
        &Silent,
    )
    .unwrap();
    assert_eq!(sor1.x, gs.x);
    assert_eq!(sor1.iterations, gs.iterations);
    for (kind, o) in [
        (SolverKind::Sor, with(30, 0.8)),
        (SolverKind::Sor, with(30, 1.5)),
        (SolverKind::Gmres, with(1, 1.2)),
        (SolverKind::Gmres, with(3, 1.2)),
        (SolverKind::GmresBj, with(5, 1.2)),
        // Beyond the 216 unknowns: full GMRES on at most 217 vectors.
        (
            SolverKind::Gmres,
            with(polarad::radiosity::solvers::MAX_GMRES_RESTART, 1.2),
        ),
    ] {
        let r = solvers::solve_with_options(op, sys.rhs(), kind, 1e-10, &o, &Silent)
            .unwrap_or_else(|e| panic!("{} {o:?}: {e}", kind.name()));
        let d = max_rel_diff(&r.x, &reference.x);
        assert!(d < 1e-9, "{} {o:?} differs from LU by {d}", kind.name());
    }
    for bad in [
        with(0, 1.2),
        with(30, 0.0),
        with(30, 2.0),
        with(30, f64::NAN),
    ] {
        let e = solvers::solve_with_options(op, sys.rhs(), SolverKind::Sor, 1e-10, &bad, &Silent)
            .unwrap_err();
        assert!(matches!(e, Error::Input(_)), "{e:?}");
    }
    // Gauss–Seidel's gather form is the same sweep as its column form on the dense matrix.
    let column = solvers::solve(op, sys.rhs(), SolverKind::GaussSeidel, 1e-10, &Silent).unwrap();
    let gather = solvers::solve(
        &GatherOnly(op),
        sys.rhs(),
        SolverKind::GaussSeidel,
        1e-10,
        &Silent,
    )
    .unwrap();
    assert_eq!(column.iterations, gather.iterations);
    assert!(max_rel_diff(&gather.x, &column.x) < 1e-12);
    // LU needs the dense matrix.
    let e = solvers::solve(&GatherOnly(op), sys.rhs(), SolverKind::Lu, 1e-10, &Silent).unwrap_err();
    assert!(e.to_string().contains("needs a dense matrix"), "{e}");
}

#[test]
fn the_dense_operator_applies_its_matrix_and_transpose() {
    let n = 8;
    let a: Vec<f64> = (0..n * n).map(|k| ((k * 7919) % 13) as f64 - 6.0).collect();
    let op = DenseOperator::from_column_major(n, a.clone());
    let x: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
    let (mut y, mut yt) = (vec![0.0; n], vec![0.0; n]);
    op.apply(&x, &mut y);
    op.transpose_apply(&x, &mut yt).unwrap();
    for i in 0..n {
        let row: f64 = (0..n).map(|j| a[j * n + i] * x[j]).sum();
        let col: f64 = (0..n).map(|j| a[i * n + j] * x[j]).sum();
        assert_eq!(y[i], row);
        assert_eq!(yt[i], col);
    }
    for p in 0..2 {
        let g = op.block_row_times(p, &x);
        for r in 0..4 {
            assert_eq!(g[r], y[4 * p + r]);
        }
        let mut r1 = vec![0.0; n];
        op.sub_block_column(p, &Vector4::new(1.0, 2.0, 3.0, 4.0), &mut r1);
        let mut r2 = vec![0.0; n];
        GatherOnly(&op).sub_block_column(p, &Vector4::new(1.0, 2.0, 3.0, 4.0), &mut r2);
        assert_eq!(r1, r2);
    }
}

fn dense_system(n: usize, diag: f64, b: f64) -> System {
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        a[i * n + i] = diag;
    }
    System::new(Box::new(DenseOperator::from_column_major(n, a)), vec![b; n])
}

#[test]
fn a_system_that_does_not_converge_is_refused_with_iterations_and_residual() {
    // A = 2I: Jacobi's x ← x + (b − A x) flips between b and 0, residual 1 forever.
    let sys = dense_system(8, 2.0, 1.0);
    match solvers::solve(
        sys.operator(),
        sys.rhs(),
        SolverKind::Jacobi,
        1e-10,
        &Silent,
    ) {
        Err(Error::NoConvergence {
            solver,
            iterations,
            residual,
            message,
        }) => {
            assert_eq!(solver, "jacobi");
            assert_eq!(iterations, MAX_ITERATIONS);
            assert!((residual - 1.0).abs() < 1e-12, "{residual}");
            assert!(message.contains("10000 iterations"), "{message}");
            assert!(message.contains("try --solver lu"), "{message}");
        }
        other => panic!("expected NoConvergence, got {other:?}"),
    }
    // Every iterative solver refuses with its name, the iterations and the residual when
    // it stalls or breaks down: a singular system with no solution.
    for kind in ITERATIVE {
        let e = solvers::solve(
            &Stalling,
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            kind,
            1e-10,
            &Silent,
        );
        match e {
            Err(Error::NoConvergence {
                solver,
                iterations,
                residual,
                message,
            }) => {
                assert_eq!(solver, kind.name());
                assert!(residual > 1e-10, "{}: {residual}", kind.name());
                assert!(
                    message.contains(&format!("{iterations} iterations")),
                    "{message}"
                );
                assert!(message.contains(&format!("{residual:.3e}")), "{message}");
                println!("{message}");
            }
            other => panic!("{}: expected NoConvergence, got {other:?}", kind.name()),
        }
    }
    // Gauss–Seidel solves it in one sweep.
    let r = solvers::solve(
        sys.operator(),
        sys.rhs(),
        SolverKind::GaussSeidel,
        1e-10,
        &Silent,
    )
    .unwrap();
    assert_eq!(r.iterations, 1);
    // A non-finite system: every iterative solver says so and stops early, without
    // advising LU.
    let nan = dense_system(8, f64::NAN, 1.0);
    for kind in ITERATIVE {
        match solvers::solve(nan.operator(), nan.rhs(), kind, 1e-10, &Silent) {
            Err(Error::NoConvergence {
                iterations,
                residual,
                message,
                ..
            }) => {
                assert!(!residual.is_finite());
                assert!(iterations < 3, "{iterations}");
                assert!(message.contains("not finite"), "{message}");
                assert!(!message.contains("--solver lu"), "{message}");
            }
            other => panic!("{}: expected NoConvergence, got {other:?}", kind.name()),
        }
    }
}

/// A singular operator (every row of A is zero except a cyclic shift of the I
/// components between two patches, and zeros on the rest): A x = b has no solution for
/// b = e_0, so no iterative solver can converge, and each must say so.
struct Stalling;

impl Operator for Stalling {
    fn name(&self) -> &'static str {
        "stalling"
    }
    fn nrows(&self) -> usize {
        8
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        // A = [[0, 0], [0, 0]] on patch 0's I, ... : y_0 = 0, y_4 = x_0; the rest 0.
        y.fill(0.0);
        y[4] = x[0];
    }
    fn block_diagonal(&self) -> Vec<Matrix4<f64>> {
        vec![Matrix4::zeros(); 2]
    }
    fn block_row_times(&self, i: usize, x: &[f64]) -> Vector4<f64> {
        let mut y = vec![0.0; 8];
        self.apply(x, &mut y);
        Vector4::from_column_slice(&y[4 * i..4 * i + 4])
    }
    fn memory_bytes(&self) -> u64 {
        0
    }
}

#[test]
fn lu_refuses_a_singular_system() {
    let sys = dense_system(8, 0.0, 1.0);
    match solvers::solve(sys.operator(), sys.rhs(), SolverKind::Lu, 1e-10, &Silent) {
        Err(Error::NoConvergence {
            solver, message, ..
        }) => {
            assert_eq!(solver, "lu");
            assert!(message.contains("singular"), "{message}");
        }
        other => panic!("expected an error, got {other:?}"),
    }
}

/// A = D + u vᵀ, never stored: a tiny matrix-free operator defined outside the library.
struct DiagonalPlusRankOne {
    d: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
}

impl DiagonalPlusRankOne {
    fn new(n: usize) -> Self {
        let f = |k: usize, s: usize| (((k * s + 3) % 11) as f64 - 5.0) / 5.0;
        DiagonalPlusRankOne {
            d: (0..n).map(|k| 1.0 + 0.2 * f(k, 7)).collect(),
            u: (0..n).map(|k| 0.1 * f(k, 5)).collect(),
            v: (0..n).map(|k| 0.1 * f(k, 3)).collect(),
        }
    }
    fn entry(&self, r: usize, c: usize) -> f64 {
        (if r == c { self.d[r] } else { 0.0 }) + self.u[r] * self.v[c]
    }
}

impl Operator for DiagonalPlusRankOne {
    fn name(&self) -> &'static str {
        "diagonal-plus-rank-one"
    }
    fn nrows(&self) -> usize {
        self.d.len()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let vx: f64 = self.v.iter().zip(x).map(|(a, b)| a * b).sum();
        for i in 0..x.len() {
            y[i] = self.d[i] * x[i] + self.u[i] * vx;
        }
    }
    fn block_diagonal(&self) -> Vec<Matrix4<f64>> {
        (0..self.npatches())
            .map(|p| Matrix4::from_fn(|r, c| self.entry(4 * p + r, 4 * p + c)))
            .collect()
    }
    fn block_row_times(&self, i: usize, x: &[f64]) -> Vector4<f64> {
        let vx: f64 = self.v.iter().zip(x).map(|(a, b)| a * b).sum();
        Vector4::from_fn(|r, _| self.d[4 * i + r] * x[4 * i + r] + self.u[4 * i + r] * vx)
    }
    fn memory_bytes(&self) -> u64 {
        (3 * self.d.len() * 8) as u64
    }
}

#[test]
fn a_matrix_free_operator_plugs_into_the_iterative_solvers() {
    let n = 40;
    let op = DiagonalPlusRankOne::new(n);
    let b: Vec<f64> = (0..n).map(|k| 1.0 + (k % 4) as f64).collect();
    // The reference: LU of the same entries written out densely.
    let mut a = vec![0.0; n * n];
    for c in 0..n {
        for r in 0..n {
            a[c * n + r] = op.entry(r, c);
        }
    }
    let dense = DenseOperator::from_column_major(n, a);
    let reference = solvers::solve(&dense, &b, SolverKind::Lu, 1e-13, &Silent).unwrap();
    for kind in ITERATIVE {
        let r = solvers::solve(&op, &b, kind, 1e-11, &Silent)
            .unwrap_or_else(|e| panic!("{}: {e}", kind.name()));
        let d = max_rel_diff(&r.x, &reference.x);
        println!("{}: {} iterations, {d:.1e}", kind.name(), r.iterations);
        assert!(d < 1e-9, "{}: {d}", kind.name());
        assert!(r.residual <= 1e-11);
    }
    let e = solvers::solve(&op, &b, SolverKind::Lu, 1e-10, &Silent).unwrap_err();
    assert!(matches!(e, Error::Input(_)), "{e:?}");
    assert!(e.to_string().contains("diagonal-plus-rank-one"), "{e}");
    assert!(op.transpose_apply(&b, &mut vec![0.0; n]).is_err());
}

#[derive(Default)]
struct Recorder {
    statuses: AtomicU64,
    advanced: AtomicU64,
    cancel_after: Option<u64>,
}

impl Progress for Recorder {
    fn advance(&self, n: u64) {
        self.advanced.fetch_add(n, Ordering::Relaxed);
    }
    fn status(&self, msg: &str) {
        assert!(msg.contains("residual"), "{msg}");
        self.statuses.fetch_add(1, Ordering::Relaxed);
    }
    fn cancelled(&self) -> bool {
        self.cancel_after
            .is_some_and(|k| self.advanced.load(Ordering::Relaxed) >= k)
    }
}

#[test]
fn iterative_solvers_report_every_iteration_and_can_be_cancelled() {
    let op = DiagonalPlusRankOne::new(40);
    let b = vec![1.0; 40];
    for kind in ITERATIVE {
        let p = Recorder::default();
        let r = solvers::solve(&op, &b, kind, 1e-10, &p).unwrap();
        assert!(r.iterations > 1);
        assert_eq!(p.advanced.load(Ordering::Relaxed), r.iterations as u64);
        assert_eq!(p.statuses.load(Ordering::Relaxed), r.iterations as u64 + 1);
        let p = Recorder {
            cancel_after: Some(1),
            ..Recorder::default()
        };
        let e = solvers::solve(&op, &b, kind, 1e-10, &p).unwrap_err();
        assert!(matches!(e, Error::Cancelled), "{}: {e:?}", kind.name());
        assert_eq!(p.advanced.load(Ordering::Relaxed), 1);
    }
}

#[test]
fn memory_is_counted_per_solver_and_refused_with_the_right_advice() {
    let np = 10;
    let one = memory_needed(np, SolverKind::GaussSeidel);
    assert_eq!(one, (4 * np as u64).pow(2) * 8);
    assert_eq!(memory_needed(np, SolverKind::Lu), 2 * one);
    for kind in [SolverKind::Jacobi, SolverKind::Bicgstab] {
        assert_eq!(memory_needed(np, kind), one);
    }
    let scene = small_paper_room();
    let opts = |solver| Options {
        solver,
        memory_limit: Some(1000),
        ..Options::default()
    };
    match check_memory(&scene, &opts(SolverKind::Lu)) {
        Err(Error::Memory {
            needed,
            available,
            message,
        }) => {
            assert_eq!(needed, memory_needed(scene.patches.len(), SolverKind::Lu));
            assert_eq!(available, 1000);
            assert!(
                message.contains("--solver jacobi, gauss-seidel, bicgstab"),
                "{message}"
            );
            assert!(message.contains("lu holds 2"), "{message}");
        }
        other => panic!("expected a memory refusal, got {other:?}"),
    }
    let e = check_memory(&scene, &opts(SolverKind::GaussSeidel)).unwrap_err();
    assert!(matches!(e, Error::Memory { .. }));
    assert!(!e.to_string().contains("--solver"), "{e}");
}

#[test]
fn solver_names_parse_back() {
    for kind in SolverKind::ALL {
        assert_eq!(SolverKind::parse(kind.name()).unwrap(), kind);
    }
    assert_eq!(SolverKind::parse("gs").unwrap(), SolverKind::GaussSeidel);
    assert_eq!(SolverKind::parse("krylov").unwrap(), SolverKind::Bicgstab);
    assert_eq!(SolverKind::parse("gmres-bj").unwrap(), SolverKind::GmresBj);
    let e = SolverKind::parse("cg").unwrap_err();
    assert!(e.to_string().contains("lu, jacobi, gauss-seidel, bicgstab"));
}

/// `solve_from` (defect correction from a first guess) meets the same tolerance relative
/// to b as a solve from scratch, with fewer iterations from a guess near the answer and
/// none from the answer itself; the solution agrees with LU to the tolerance's reach
/// (1e-9: the residual tolerance 1e-10 times the condition number of I − K, about 2 here,
/// with margin).
#[test]
fn solving_from_a_first_guess_meets_the_same_tolerance() {
    let scene = small_paper_room();
    let sys = assemble(&scene, Polarization::Polarized, &Accuracy::default());
    let op = sys.operator();
    let reference = solvers::solve(op, sys.rhs(), SolverKind::Lu, 1e-13, &Silent).unwrap();
    for kind in [SolverKind::Jacobi, SolverKind::Bicgstab] {
        let cold = solvers::solve(op, sys.rhs(), kind, 1e-10, &Silent).unwrap();
        // A guess 1% off the answer, unevenly.
        let guess: Vec<f64> = reference
            .x
            .iter()
            .enumerate()
            .map(|(i, x)| x * (1.0 + 0.01 * ((i % 7) as f64 - 3.0) / 3.0))
            .collect();
        let warm = solvers::solve_from(op, sys.rhs(), &guess, kind, 1e-10, &Silent).unwrap();
        assert!(warm.residual <= 1e-10, "{}: {}", kind.name(), warm.residual);
        assert_eq!(warm.residual, sys.relative_residual(&warm.x));
        assert!(max_rel_diff(&warm.x, &reference.x) < 1e-9);
        // Jacobi gains an iteration per factor ρ(K) ≈ 0.5 of the first residual; BiCGStab
        // needs only 5 here from scratch, so it may need as many from the guess.
        let fewer = match kind {
            SolverKind::Jacobi => warm.iterations + 3 <= cold.iterations,
            _ => warm.iterations <= cold.iterations,
        };
        assert!(
            fewer,
            "{}: {} iterations from the guess, {} from scratch",
            kind.name(),
            warm.iterations,
            cold.iterations
        );
        assert_eq!(*warm.history.last().unwrap(), warm.residual);
        // From the answer itself: nothing to do.
        let done = solvers::solve_from(op, sys.rhs(), &reference.x, kind, 1e-10, &Silent).unwrap();
        assert_eq!(done.iterations, 0);
        assert_eq!(done.x, reference.x);
    }
}

/// A GMRES restart length beyond any use is refused (a huge one had overflowed the
/// workspace estimate and panicked allocating; 10⁸ had aborted on memory with 96
/// unknowns); one above the number of unknowns runs as full GMRES (the solvers' test
/// above solves with the largest length accepted).
#[test]
fn gmres_restart_lengths_are_bounded_and_cut_to_the_unknowns() {
    use polarad::radiosity::solvers::{SolverOptions, MAX_GMRES_RESTART};
    for m in [0, MAX_GMRES_RESTART + 1, usize::MAX] {
        let o = SolverOptions {
            gmres_restart: m,
            ..SolverOptions::default()
        };
        let e = o.check().unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("MAX_GMRES_RESTART"),
            "{e}"
        );
    }
    let ok = SolverOptions {
        gmres_restart: MAX_GMRES_RESTART,
        ..SolverOptions::default()
    };
    ok.check().expect("the largest restart length is accepted");
}
