//! `polarad mueller`: the Fresnel or material Mueller matrix at given cosines, as CSV.

use clap::Args;
use polarad::error::{Error, Result};
use polarad::optics::material::Material;
use polarad::report::output;
use polarad::scene::limits::{MAX_IOR, MAX_IOR_K, MIN_IOR};

#[derive(Args)]
pub struct MuellerArgs {
    /// Real part n of the complex index η = n + ik (n > 0).
    #[arg(long, allow_hyphen_values = true)]
    pub eta: f64,
    /// Imaginary part k of η (k >= 0; the sign is irrelevant to the matrix).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub k: f64,
    /// Comma-separated incidence cosines in [0, 1], e.g. 1,0.8,0.5.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    pub cos: Vec<f64>,
    /// Fresnel fraction a in [0, 1]: print the material matrix a·M_F + (1 − a)·ρ_d·E11.
    #[arg(long, requires = "lambert", allow_hyphen_values = true)]
    pub fresnel_fraction: Option<f64>,
    /// Lambertian reflectance ρ_d in [0, 1] (with --fresnel-fraction).
    #[arg(long, requires = "fresnel_fraction", allow_hyphen_values = true)]
    pub lambert: Option<f64>,
}

pub fn run(a: &MuellerArgs) -> Result<()> {
    if !(MIN_IOR..=MAX_IOR).contains(&a.eta) {
        return Err(Error::input(format!(
            "--eta must be > 0, from {MIN_IOR:e} to {MAX_IOR:e} (the scene's ior bounds), got {:e}",
            a.eta
        )));
    }
    if !(0.0..=MAX_IOR_K).contains(&a.k) {
        return Err(Error::input(format!(
            "--k must be >= 0 and at most {MAX_IOR_K:e} (the scene's ior bounds), got {:e}",
            a.k
        )));
    }
    for &c in &a.cos {
        if !(0.0..=1.0).contains(&c) {
            return Err(Error::input(format!(
                "--cos values must lie in [0, 1], got {c}"
            )));
        }
    }
    let material = match (a.fresnel_fraction, a.lambert) {
        (Some(f), Some(l)) => {
            if !(0.0..=1.0).contains(&f) {
                return Err(Error::input(format!(
                    "--fresnel-fraction must lie in [0, 1], got {f}"
                )));
            }
            if !(0.0..=1.0).contains(&l) {
                return Err(Error::input(format!(
                    "--lambert must lie in [0, 1], got {l}"
                )));
            }
            Some(Material::new("cli", l, f, a.eta, a.k))
        }
        _ => None,
    };
    let mut out = String::from("cos");
    for r in 0..4 {
        for c in 0..4 {
            out.push_str(&format!(",m{r}{c}"));
        }
    }
    out.push('\n');
    for &c in &a.cos {
        let m = match &material {
            Some(mat) => mat.reflection_matrix(c),
            None => polarad::optics::fresnel::mueller(c, a.eta, a.k),
        };
        if (0..4).any(|r| (0..4).any(|col| !m[(r, col)].is_finite())) {
            return Err(Error::failure(format!(
                "the Mueller matrix at cos {c} with eta {:e}, k {:e} is not finite",
                a.eta, a.k
            )));
        }
        out.push_str(&output::num(c));
        for r in 0..4 {
            for col in 0..4 {
                out.push(',');
                out.push_str(&format!("{:.9}", m[(r, col)] + 0.0));
            }
        }
        out.push('\n');
    }
    print!("{out}");
    Ok(())
}
