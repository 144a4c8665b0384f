//! Which deterministic discretization a solve uses: the dense patch system (§6) or the
//! hierarchical one (§10), given or chosen for the scene (`auto`, the default of
//! `polarad solve` and of Python's `Scene.solve`).

use crate::error::{Error, Result};
use crate::radiosity::solvers::SolverKind;
use crate::scene::Scene;

/// The deterministic discretizations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Uniform patches, every pair integrated: a dense 4N × 4N system.
    Dense,
    /// Quadtree elements linked where the transfer needs them.
    Hierarchical,
}

impl Method {
    /// "dense", "hierarchical" (or "hr"); "auto" gives None (the scene decides:
    /// [`Method::auto`]).
    pub fn parse(s: &str) -> Result<Option<Method>> {
        match s {
            "auto" => Ok(None),
            "dense" => Ok(Some(Method::Dense)),
            "hierarchical" | "hr" => Ok(Some(Method::Hierarchical)),
            _ => Err(Error::input(format!(
                "unknown method '{s}'; choose one of: auto, dense, hierarchical"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Dense => "dense",
            Method::Hierarchical => "hierarchical",
        }
    }

    /// The method `auto` takes for `scene`, and why: dense where no part hides another
    /// (a convex enclosure: the dense blocks need no shadow tests, and the paper room at
    /// its 12 divisions solves in seconds with error columns that cover Monte Carlo),
    /// hierarchical otherwise. Where parts hide one another the dense blocks are
    /// shadow-tested and refined along every shadow edge (the furniture room did not
    /// finish in 10 minutes; hierarchical: seconds), and a scene lit past occluders only
    /// carries a shadow error the dense error columns do not see (the glowing wall of
    /// tests/fixtures/glowing_wall.toml: dense 2.6e-4 below its exact value with
    /// I_err 1e-8, hierarchical within its error columns).
    pub fn auto(scene: &Scene) -> (Method, &'static str) {
        if scene.geometry.is_convex_enclosure() {
            (Method::Dense, "no part of the scene hides another")
        } else {
            (Method::Hierarchical, "parts of the scene hide one another")
        }
    }

    /// The method a solve uses: the one given; else the one a given option implies
    /// (`hierarchical_only`: an option only the hierarchical method takes, as eps or
    /// target_err; `dense_only`: one only the dense method takes, as the LU solver or a
    /// cell budget); else [`Method::auto`]'s, with its reason (None when not chosen
    /// automatically).
    pub fn choose(
        given: Option<Method>,
        hierarchical_only: bool,
        dense_only: bool,
        scene: &Scene,
    ) -> (Method, Option<&'static str>) {
        match Method::implied(given, hierarchical_only, dense_only) {
            Some(m) => (m, None),
            None => {
                let (m, why) = Method::auto(scene);
                (m, Some(why))
            }
        }
    }

    /// [`Method::choose`] before the scene is known: None where [`Method::auto`] decides.
    pub fn implied(
        given: Option<Method>,
        hierarchical_only: bool,
        dense_only: bool,
    ) -> Option<Method> {
        given.or(if hierarchical_only {
            Some(Method::Hierarchical)
        } else if dense_only {
            Some(Method::Dense)
        } else {
            None
        })
    }

    /// The linear solver a solve by this method uses unless one is given.
    pub fn default_solver(self) -> SolverKind {
        match self {
            Method::Dense => SolverKind::GaussSeidel,
            Method::Hierarchical => SolverKind::Jacobi,
        }
    }

    /// Refuses a solver the method cannot use (LU needs the dense matrix).
    pub fn check_solver(self, solver: SolverKind) -> Result<()> {
        if self == Method::Hierarchical && solver == SolverKind::Lu {
            return Err(Error::input(
                "solver lu needs a dense matrix; with the hierarchical method choose jacobi, bicgstab or gauss-seidel",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_auto_is_none() {
        for m in [Method::Dense, Method::Hierarchical] {
            assert_eq!(Method::parse(m.name()).unwrap(), Some(m));
        }
        assert_eq!(Method::parse("auto").unwrap(), None);
        let e = Method::parse("sparse").unwrap_err().to_string();
        assert!(e.contains("auto, dense, hierarchical"), "{e}");
        assert!(Method::Hierarchical.check_solver(SolverKind::Lu).is_err());
        assert!(Method::Dense.check_solver(SolverKind::Lu).is_ok());
    }
}
