//! The seed paper's experiment: floor illuminance in the 1 m room as the walls' Fresnel
//! fraction a goes from 0 to 1, polarized and polarization-blind, deterministic with a
//! Monte Carlo check; the table, paper.csv, and the figures.

use crate::error::{Error, Result};
use crate::mc::{self, McOptions, Mode};
use crate::optics::stokes::degree_of_polarization;
use crate::optics::Polarization;
use crate::progress::Progress;
use crate::radiosity::Options;
use crate::report::output::{csv_bytes, num, write_atomic};
use crate::report::plot::{heat_map, line_chart, Series};
use crate::report::sweep::{sweep_header, sweep_rows, sweep_solve, SweepPoint, SweepSpec};
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// The swept value.
pub const PARAMETER: &str = "materials.wall.fresnel_fraction";
/// Values of a with a Monte Carlo check.
pub const MC_VALUES: [f64; 4] = [0.0, 0.2, 0.6, 1.0];
/// The value of a of the maps.
pub const MAP_VALUE: f64 = 0.6;

pub struct PaperOptions {
    pub scene: PathBuf,
    pub out: PathBuf,
    /// Walks of each Monte Carlo check.
    pub walks: u64,
    pub seed: u64,
}

/// One row of the printed table (the floor centre).
#[derive(Clone, Debug)]
pub struct Row {
    pub a: f64,
    pub polarized: f64,
    pub scalar: f64,
    /// Monte Carlo (continuous, polarized) mean and standard error, where run.
    pub mc: Option<(f64, f64)>,
}

pub struct PaperReport {
    pub rows: Vec<Row>,
    pub files: Vec<PathBuf>,
    pub patches: usize,
    pub seconds: f64,
}

fn centre_index(scene: &Scene) -> Result<usize> {
    scene
        .detectors
        .iter()
        .position(|d| (d.position - glam::DVec3::new(0.5, 0.5, 0.0)).length() < 1e-9)
        .ok_or_else(|| {
            Error::input("the paper scene needs a detector at the floor centre (0.5, 0.5, 0)")
        })
}

fn set_range(scene: &Scene, name: &str) -> Result<std::ops::Range<usize>> {
    scene
        .detector_sets
        .iter()
        .find(|s| s.name == name)
        .map(|s| s.range.clone())
        .ok_or_else(|| Error::input(format!("the paper scene needs a detector set '{name}'")))
}

pub fn run(opts: &PaperOptions, progress: &dyn Progress) -> Result<PaperReport> {
    let t0 = std::time::Instant::now();
    let spec = SweepSpec::parse(&format!("{PARAMETER}=0:1:0.1"))?;
    let solve = sweep_solve(
        &opts.scene,
        &[],
        &spec,
        &Polarization::ALL,
        &Options::default(),
        progress,
    )?;
    let scene = Scene::load(&opts.scene, &[format!("{PARAMETER}=0")])?;
    let centre = centre_index(&scene)?;
    let line = set_range(&scene, "floor_line")?;

    // Monte Carlo checks on the floor line only (the grid would multiply the cost by 37).
    let mut mc = Vec::new();
    for &a in &MC_VALUES {
        let mut s = Scene::load(&opts.scene, &[format!("{PARAMETER}={}", num(a))])?;
        s.detectors.truncate(line.end);
        s.detectors.drain(..line.start);
        s.detector_sets.retain(|d| d.name == "floor_line");
        s.detector_sets[0].range = 0..s.detectors.len();
        let r = mc::run_with(
            &s,
            &McOptions {
                walks: opts.walks,
                seed: opts.seed,
                mode: Mode::Continuous,
                polarization: Polarization::Polarized,
                threads: None,
                ..Default::default()
            },
            progress,
        )?;
        mc.push((
            s,
            SweepPoint {
                value: a,
                polarization: Polarization::Polarized,
                method: "mc",
                irradiance: r.irradiance,
                std_error: Some(r.std_error),
                radiosity: None,
            },
        ));
    }
    let mc_centre = centre - line.start;

    // paper.csv: every deterministic row, then the Monte Carlo rows (floor line).
    let mut rows = sweep_rows(&scene, &solve, true, true);
    for (s, p) in &mc {
        rows.extend(sweep_rows(s, std::slice::from_ref(p), true, true));
    }
    let mut files = Vec::new();
    let csv = opts.out.join("paper.csv");
    write_atomic(
        &csv,
        &csv_bytes(&sweep_header(true, true), rows.into_iter())?,
    )?;
    files.push(csv);

    let at = |polarization: Polarization, a: f64| {
        solve
            .iter()
            .find(|p| p.polarization == polarization && (p.value - a).abs() < 1e-9)
            .expect("swept value")
    };
    let table: Vec<Row> = spec
        .values
        .iter()
        .map(|&a| Row {
            a,
            polarized: at(Polarization::Polarized, a).irradiance[centre][0],
            scalar: at(Polarization::Scalar, a).irradiance[centre][0],
            mc: mc
                .iter()
                .find(|(_, p)| (p.value - a).abs() < 1e-9)
                .map(|(_, p)| {
                    (
                        p.irradiance[mc_centre][0],
                        p.std_error.as_ref().unwrap()[mc_centre][0],
                    )
                }),
        })
        .collect();

    // Fig. 2 of the paper: floor illuminance along the centre line for several a.
    let mut order: Vec<usize> = line.clone().collect();
    order.sort_by(|&i, &j| {
        scene.detectors[i]
            .position
            .x
            .total_cmp(&scene.detectors[j].position.x)
    });
    let mut series = Vec::new();
    for &a in &MC_VALUES {
        let p = at(Polarization::Polarized, a);
        series.push(Series {
            label: format!("a = {a} (deterministic)"),
            points: order
                .iter()
                .map(|&i| (scene.detectors[i].position.x, p.irradiance[i][0]))
                .collect(),
            err: None,
            markers_only: false,
        });
    }
    for (_, p) in &mc {
        let se = p.std_error.as_ref().unwrap();
        series.push(Series {
            label: format!("a = {} (Monte Carlo, ±2 se)", p.value),
            points: order
                .iter()
                .map(|&i| {
                    (
                        scene.detectors[i].position.x,
                        p.irradiance[i - line.start][0],
                    )
                })
                .collect(),
            err: Some(order.iter().map(|&i| 2.0 * se[i - line.start][0]).collect()),
            markers_only: true,
        });
    }
    files.extend(line_chart(
        &opts.out.join("floor_line"),
        &["svg", "png"],
        "Floor illuminance along y = 0.5 (1 m room, disk lamp, ρd = 0.5, η = 1.5)",
        "x (m)",
        "illuminance E (flux 1 ⇒ lx per lm)",
        &series,
    )?);

    // Relative differences at the floor centre.
    let e0 = table[0].polarized;
    let s0 = table[0].scalar;
    let mut rel = vec![
        Series {
            label: "polarized vs a = 0".into(),
            points: table
                .iter()
                .map(|r| (r.a, 100.0 * (r.polarized / e0 - 1.0)))
                .collect(),
            err: None,
            markers_only: false,
        },
        Series {
            label: "scalar vs a = 0".into(),
            points: table
                .iter()
                .map(|r| (r.a, 100.0 * (r.scalar / s0 - 1.0)))
                .collect(),
            err: None,
            markers_only: false,
        },
    ];
    if let Some((m0, s0)) = table[0].mc {
        let pts: Vec<&Row> = table.iter().filter(|r| r.mc.is_some()).collect();
        rel.push(Series {
            label: "Monte Carlo vs its a = 0 (±2 se)".into(),
            points: pts
                .iter()
                .map(|r| (r.a, 100.0 * (r.mc.unwrap().0 / m0 - 1.0)))
                .collect(),
            err: Some(
                pts.iter()
                    .map(|r| {
                        let (m, s) = r.mc.unwrap();
                        200.0 * (m / m0) * ((s / m).powi(2) + (s0 / m0).powi(2)).sqrt()
                    })
                    .collect(),
            ),
            markers_only: true,
        });
    }
    files.extend(line_chart(
        &opts.out.join("floor_centre_difference"),
        &["svg", "png"],
        "Floor-centre illuminance: relative difference (%)",
        "Fresnel fraction a",
        "difference (%)",
        &rel,
    )?);

    // Polarization itself: polarized against scalar transport of the same materials.
    files.extend(line_chart(
        &opts.out.join("floor_centre_polarization"),
        &["svg", "png"],
        "Floor centre: polarized against scalar transport, same materials (%)",
        "Fresnel fraction a",
        "E_polarized / E_scalar − 1 (%)",
        &[Series {
            label: "polarized vs scalar (deterministic)".into(),
            points: table
                .iter()
                .map(|r| (r.a, 100.0 * (r.polarized / r.scalar - 1.0)))
                .collect(),
            err: None,
            markers_only: false,
        }],
    )?);

    // Maps at a = MAP_VALUE.
    let pm = at(Polarization::Polarized, MAP_VALUE);
    let grid = set_range(&scene, "floor_grid")?;
    let n = (grid.len() as f64).sqrt().round() as usize;
    if n * n == grid.len() {
        let values: Vec<Vec<f64>> = (0..n)
            .map(|j| {
                (0..n)
                    .map(|i| pm.irradiance[grid.start + j * n + i][0])
                    .collect()
            })
            .collect();
        files.extend(heat_map(
            &opts.out.join("floor_grid_map"),
            &["svg", "png"],
            &format!("Floor illuminance, a = {MAP_VALUE}"),
            "x (m)",
            "y (m)",
            "E (lx per lm)",
            &values,
            (0.0, 1.0),
            (0.0, 1.0),
        )?);
    }
    let b = pm.radiosity.as_ref().expect("deterministic radiosity");
    let wall: Vec<usize> = (0..scene.patches.len())
        .filter(|&i| scene.parts[scene.patches[i].part].name.ends_with("/y_min"))
        .collect();
    if !wall.is_empty() {
        let mut xs: Vec<f64> = wall.iter().map(|&i| scene.patches[i].centroid.x).collect();
        let mut zs: Vec<f64> = wall.iter().map(|&i| scene.patches[i].centroid.z).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        zs.sort_by(f64::total_cmp);
        zs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        let mut values = vec![vec![0.0; xs.len()]; zs.len()];
        for &i in &wall {
            let c = scene.patches[i].centroid;
            let ix = xs.iter().position(|x| (x - c.x).abs() < 1e-9).unwrap();
            let iz = zs.iter().position(|z| (z - c.z).abs() < 1e-9).unwrap();
            values[iz][ix] = degree_of_polarization(&b[i]);
        }
        files.extend(heat_map(
            &opts.out.join("wall_dop_map"),
            &["svg", "png"],
            &format!("Degree of polarization of the radiosity, wall y = 0, a = {MAP_VALUE}"),
            "x (m)",
            "z (m)",
            "degree of polarization",
            &values,
            (0.0, 1.0),
            (0.0, 1.0),
        )?);
    }
    Ok(PaperReport {
        rows: table,
        files,
        patches: scene.patches.len(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn zero_rounding(x: f64) -> f64 {
    if x.abs() < 1e-9 {
        0.0
    } else {
        x
    }
}

/// The printed table.
pub fn table_text(rows: &[Row]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let (e0, s0) = (rows[0].polarized, rows[0].scalar);
    let _ = writeln!(
        s,
        "{:>4}  {:>10}  {:>10}  {:>9}  {:>9}  {:>11}  {:>21}",
        "a", "E pol", "E scalar", "pol vs 0", "sca vs 0", "pol vs sca", "Monte Carlo ± se"
    );
    for r in rows {
        let mc =
            r.mc.map_or(String::new(), |(m, e)| format!("{m:.6} ± {e:.6}"));
        let _ = writeln!(
            s,
            "{:>4}  {:>10.6}  {:>10.6}  {:>8.2}%  {:>8.2}%  {:>10.4}%  {:>21}",
            num(r.a),
            r.polarized,
            r.scalar,
            100.0 * (r.polarized / e0 - 1.0),
            100.0 * (r.scalar / s0 - 1.0),
            // Identical transports differ by rounding only: print that as 0, not −0.0000%.
            zero_rounding(100.0 * (r.polarized / r.scalar - 1.0)),
            mc
        );
    }
    s
}

/// Where the bundled paper scene is: next to the current directory, or the crate's own.
pub fn default_scene() -> PathBuf {
    let local = Path::new("scenes/paper_room.toml");
    if local.exists() {
        local.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml")
    }
}
