//! Minimal reproduction: faer 0.24.4's `matrix_free::bicgstab` with
//! `InitialGuessStatus::Zero` returns Ok without solving (the residual r = b − A·0 = b is
//! never written: `r` is left as uninitialized scratch memory, then copied into p and r̃).
//! With `MaybeNonZero` and a zeroed `out` it solves the same system.
//! Run: cargo run --release --example faer_bicgstab_repro

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::matrix_free::bicgstab::{bicgstab, bicgstab_scratch, BicgParams};
use faer::matrix_free::{IdentityPrecond, InitialGuessStatus};
use faer::{mat, Mat, Par};

fn main() {
    // A small, well-conditioned non-symmetric system.
    let a = mat![
        [1.0, -0.2, 0.1, 0.0],
        [-0.1, 1.0, -0.3, 0.1],
        [0.0, -0.2, 1.0, -0.1],
        [0.2, 0.0, -0.1, 1.0f64],
    ];
    let b = mat![[1.0], [2.0], [3.0], [4.0f64]];
    let id = IdentityPrecond { dim: 4 };
    for guess in [InitialGuessStatus::Zero, InitialGuessStatus::MaybeNonZero] {
        let mut x = Mat::<f64>::zeros(4, 1);
        let params = BicgParams {
            initial_guess: guess,
            rel_tolerance: 1e-12,
            max_iters: 100,
            ..Default::default()
        };
        let mut mem = MemBuffer::new(bicgstab_scratch(id, id, a.as_ref(), 1, Par::Seq));
        let info = bicgstab(
            x.as_mut(),
            id,
            id,
            a.as_ref(),
            b.as_ref(),
            params,
            |_| {},
            Par::Seq,
            MemStack::new(&mut mem),
        );
        let true_res = (&a * &x - &b).norm_l2() / b.norm_l2();
        println!("{guess:?}: {info:?}\n  true relative residual {true_res:.3e}");
    }
}
