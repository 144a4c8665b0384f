//! Scene-file validation: every class of bad input is rejected with `Error::Input`, and
//! the message names the file, the line:column of the offending value (or the offending
//! item) and what is allowed. Positive tests check that valid scenes load and that the
//! patches tile every shape exactly.

use polarad::error::Error;
use polarad::scene::Scene;
use std::path::{Path, PathBuf};

/// The name under which in-memory scenes are loaded (it must appear in every message).
const NAME: &str = "virtual/test_scene.toml";

/// A small valid scene; the error tests edit one piece of it.
const BASE: &str = r#"# test scene
[materials.wall]
lambert = 0.5
fresnel_fraction = 0.2
ior = 1.5

[[surfaces]]
name = "room"
type = "box"
min = [0.0, 0.0, 0.0]
max = [1.0, 1.0, 1.0]
material = "wall"
divisions = 2

[[luminaires]]
name = "lamp"
type = "disk"
center = [0.5, 0.5, 1.0]
normal = [0.0, 0.0, -1.0]
radius = 0.1
flux = 1.0

[[detectors]]
name = "floor"
type = "points"
normal = [0.0, 0.0, 1.0]
points = [[0.5, 0.5, 0.0], [0.25, 0.75, 0.0]]
"#;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("fixtures")
        .join(name)
}

fn load(text: &str) -> Result<Scene, Error> {
    Scene::from_str(text, Path::new(NAME), &[])
}

fn load_with(text: &str, overrides: &[&str]) -> Result<Scene, Error> {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::from_str(text, Path::new(NAME), &o)
}

/// The message of the input error (`Error::Parse` or `Error::Input`) that `r` must be.
fn input_message(r: Result<Scene, Error>, text: &str) -> String {
    match r {
        Err(e) if e.is_input() => e.to_string(),
        Err(e) => panic!("expected an input error, got {e:?}"),
        Ok(_) => panic!("the scene loaded, but it should have been rejected:\n{text}"),
    }
}

fn input_err(text: &str) -> String {
    input_message(load(text), text)
}

/// `text` with `from` replaced by `to`; `from` must occur exactly once.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(
        text.matches(from).count(),
        1,
        "the edit target {from:?} must occur once"
    );
    text.replacen(from, to, 1)
}

/// 1-based line and column (in characters) of `anchor` in `text`, found independently
/// of the crate's own position code. The anchor must occur once; a `^` in it marks the
/// position (default: its start), e.g. "lambert = ^1.5".
fn pos_of(text: &str, anchor: &str) -> (usize, usize) {
    let needle = anchor.replace('^', "");
    assert_eq!(
        text.matches(&needle).count(),
        1,
        "the anchor {needle:?} must occur once in:\n{text}"
    );
    let at = text.find(&needle).unwrap() + anchor.find('^').unwrap_or(0);
    for (i, line) in text.split('\n').enumerate() {
        let start = line.as_ptr() as usize - text.as_ptr() as usize;
        if at >= start && at <= start + line.len() {
            return (i + 1, text[start..at].chars().count() + 1);
        }
    }
    unreachable!()
}

/// Asserts that `msg` starts with "NAME:LINE:COL: " where LINE:COL is where `anchor`
/// starts in `text`, and that it contains every one of `parts`.
fn assert_at(msg: &str, text: &str, anchor: &str, parts: &[&str]) {
    let (line, col) = pos_of(text, anchor);
    let prefix = format!("{NAME}:{line}:{col}: ");
    assert!(
        msg.starts_with(&prefix),
        "expected the message to start with {prefix:?}, got:\n{msg}"
    );
    assert_mentions(msg, parts);
}

/// Asserts that `msg` names the file and contains every one of `parts`.
fn assert_mentions(msg: &str, parts: &[&str]) {
    assert!(
        msg.contains(NAME),
        "the message does not name the file {NAME}:\n{msg}"
    );
    for p in parts {
        assert!(
            msg.contains(p),
            "the message does not mention {p:?}:\n{msg}"
        );
    }
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(a.abs())
}

// ---------------------------------------------------------------------------------------
// The base scene is valid (otherwise every error test below would pass vacuously).
// ---------------------------------------------------------------------------------------

#[test]
fn base_scene_loads() {
    let s = load(BASE).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.surfaces.len(), 1);
    assert_eq!(s.patches.len(), 6 * 2 * 2);
    assert_eq!(s.luminaires.len(), 1);
    assert_eq!(s.detectors.len(), 2);
    assert_eq!(s.materials[0].fresnel_fraction, 0.2);
}

// ---------------------------------------------------------------------------------------
// Error classes
// ---------------------------------------------------------------------------------------

#[test]
fn toml_syntax_error() {
    let text = edit(BASE, "lambert = 0.5\n", "lambert = 0.5 0.7\n");
    let msg = input_err(&text);
    assert_at(&msg, &text, "lambert = ^0.5 0.7", &[]);
    // An unterminated array is reported on its line too.
    let text = edit(BASE, "radius = 0.1\n", "radius = [0.1\n");
    let msg = input_err(&text);
    let (line, _) = pos_of(&text, "radius = [0.1");
    assert!(
        msg.starts_with(&format!("{NAME}:{line}:"))
            || msg.starts_with(&format!("{NAME}:{}:", line + 1)),
        "expected a position on line {line} (or the next), got:\n{msg}"
    );
}

#[test]
fn unknown_key_at_top_level() {
    let text = format!("title = \"x\"\n{BASE}");
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "title",
        &["title", "materials", "surfaces", "detectors"],
    );
}

#[test]
fn unknown_key_inside_a_surface() {
    let text = edit(BASE, "divisions = 2\n", "divisions = 2\ncolour = \"red\"\n");
    let msg = input_err(&text);
    assert_at(&msg, &text, "colour", &["colour", "material", "divisions"]);
}

#[test]
fn key_the_surface_type_does_not_take() {
    // A known key that the type does not use: the item is named and the allowed keys listed.
    let text = edit(BASE, "divisions = 2\n", "divisions = 2\nradius = 3.0\n");
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[surfaces]]\nname = \"room\"",
        &["box", "radius", "min, max, facing"],
    );
}

#[test]
fn unknown_material() {
    let text = edit(BASE, "material = \"wall\"", "material = \"wal\"");
    let msg = input_err(&text);
    assert_at(&msg, &text, "\"wal\"", &["wal", "[wall]"]);
}

#[test]
fn lambert_outside_unit_interval() {
    for bad in ["-0.1", "1.01", "nan"] {
        let text = edit(BASE, "lambert = 0.5", &format!("lambert = {bad}"));
        let msg = input_err(&text);
        assert_at(
            &msg,
            &text,
            &format!("lambert = ^{bad}"),
            &["lambert", "[0, 1]"],
        );
    }
}

#[test]
fn fresnel_fraction_outside_unit_interval() {
    for bad in ["1.5", "-0.5"] {
        let text = edit(
            BASE,
            "fresnel_fraction = 0.2",
            &format!("fresnel_fraction = {bad}"),
        );
        let msg = input_err(&text);
        assert_at(
            &msg,
            &text,
            &format!("fresnel_fraction = ^{bad}"),
            &["fresnel_fraction", "[0, 1]"],
        );
    }
}

#[test]
fn ior_n_not_positive() {
    for bad in ["0.0", "-1.5", "[0.0, 1.0]", "[-2.0, 0.0]"] {
        let text = edit(BASE, "ior = 1.5", &format!("ior = {bad}"));
        let msg = input_err(&text);
        assert_at(
            &msg,
            &text,
            &format!("ior = ^{bad}"),
            &["ior", "n must be > 0"],
        );
    }
}

#[test]
fn ior_k_negative() {
    let text = edit(BASE, "ior = 1.5", "ior = [1.5, -0.1]");
    let msg = input_err(&text);
    assert_at(&msg, &text, "[1.5, -0.1]", &["ior", "k must be >= 0"]);
    // k = 0 is allowed (a dielectric given as a complex index).
    load(&edit(BASE, "ior = 1.5", "ior = [1.5, 0.0]")).unwrap_or_else(|e| panic!("{e}"));
}

const QUAD: &str = r#"
[[surfaces]]
name = "panel"
type = "quad"
origin = [0.2, 0.2, 0.5]
edge1 = [0.5, 0.0, 0.0]
edge2 = [0.0, 0.5, 0.0]
material = "wall"
"#;

const TRIANGLE: &str = r#"
[[surfaces]]
name = "tri"
type = "triangle"
vertices = [[0.2, 0.2, 0.5], [0.6, 0.2, 0.5], [0.2, 0.7, 0.5]]
material = "wall"
"#;

const DISK: &str = r#"
[[surfaces]]
name = "plate"
type = "disk"
center = [0.5, 0.5, 0.5]
normal = [0.0, 0.0, 1.0]
radius = 0.2
material = "wall"
"#;

/// BASE with an extra surface inserted before the luminaires.
fn with_surface(surface: &str) -> String {
    edit(
        BASE,
        "\n[[luminaires]]",
        &format!("{surface}\n[[luminaires]]"),
    )
}

#[test]
fn extra_surfaces_load() {
    // The fixtures used below are valid as written.
    for s in [QUAD, TRIANGLE, DISK] {
        let scene = load(&with_surface(s)).unwrap_or_else(|e| panic!("{e}\n{s}"));
        assert_eq!(scene.surfaces.len(), 2);
    }
}

#[test]
fn zero_area_quad() {
    // Parallel edges.
    let text = with_surface(&edit(
        QUAD,
        "edge2 = [0.0, 0.5, 0.0]",
        "edge2 = [-1.0, 0.0, 0.0]",
    ));
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[surfaces]]\nname = \"panel\"",
        &["panel", "zero area", "parallel"],
    );
    // A zero edge.
    let text = with_surface(&edit(
        QUAD,
        "edge1 = [0.5, 0.0, 0.0]",
        "edge1 = [0.0, 0.0, 0.0]",
    ));
    let msg = input_err(&text);
    assert_mentions(&msg, &["panel", "zero area"]);
}

#[test]
fn degenerate_triangle() {
    let text = with_surface(&edit(
        TRIANGLE,
        "[[0.2, 0.2, 0.5], [0.6, 0.2, 0.5], [0.2, 0.7, 0.5]]",
        "[[0.0, 0.0, 0.5], [0.5, 0.25, 0.5], [1.0, 0.5, 0.5]]",
    ));
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[0.0, 0.0, 0.5]",
        &["tri", "degenerate", "collinear"],
    );
    // A repeated vertex.
    let text = with_surface(&edit(TRIANGLE, "[0.6, 0.2, 0.5]", "[0.2, 0.2, 0.5]"));
    let msg = input_err(&text);
    assert_mentions(&msg, &["tri", "degenerate"]);
    // Not three vertices.
    let text = with_surface(&edit(TRIANGLE, ", [0.2, 0.7, 0.5]]", "]"));
    let msg = input_err(&text);
    assert_at(&msg, &text, "[[0.2, 0.2, 0.5]", &["exactly 3 vertices"]);
}

#[test]
fn non_finite_geometry() {
    // (scene text, anchor of the offending value, words the message must contain)
    let cases: Vec<(String, &str, &[&str])> = vec![
        (
            with_surface(&edit(QUAD, "[0.2, 0.2, 0.5]", "[nan, 0.2, 0.5]")),
            "[nan, 0.2, 0.5]",
            &["origin", "finite"],
        ),
        (
            with_surface(&edit(QUAD, "[0.5, 0.0, 0.0]", "[inf, 0.0, 0.0]")),
            "[inf, 0.0, 0.0]",
            &["edge1", "finite"],
        ),
        (
            with_surface(&edit(TRIANGLE, "[0.6, 0.2, 0.5]", "[0.6, -inf, 0.5]")),
            "[[0.2, 0.2, 0.5]",
            &["vertices", "finite"],
        ),
        (
            with_surface(&edit(DISK, "[0.5, 0.5, 0.5]", "[0.5, nan, 0.5]")),
            "[0.5, nan, 0.5]",
            &["center", "finite"],
        ),
        (
            with_surface(&edit(DISK, "radius = 0.2", "radius = inf")),
            "inf\n",
            &["radius", "positive finite"],
        ),
        (
            edit(BASE, "min = [0.0, 0.0, 0.0]", "min = [0.0, -inf, 0.0]"),
            "[0.0, -inf, 0.0]",
            &["min", "finite"],
        ),
        (
            edit(BASE, "max = [1.0, 1.0, 1.0]", "max = [1.0, 1.0, nan]"),
            "[1.0, 1.0, nan]",
            &["max", "finite"],
        ),
        (
            edit(BASE, "center = [0.5, 0.5, 1.0]", "center = [0.5, 0.5, inf]"),
            "[0.5, 0.5, inf]",
            &["center", "finite"],
        ),
        (
            edit(BASE, "radius = 0.1", "radius = nan"),
            "nan\n",
            &["radius", "positive finite"],
        ),
        (
            edit(
                BASE,
                "[[0.5, 0.5, 0.0], [0.25, 0.75, 0.0]]",
                "[[0.5, 0.5, 0.0], [0.25, nan, 0.0]]",
            ),
            "[[0.5, 0.5, 0.0], [0.25, nan",
            &["floor", "finite"],
        ),
        (
            edit(BASE, "normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, inf]"),
            "[0.0, 0.0, inf]",
            &["normal", "finite"],
        ),
    ];
    for (text, anchor, words) in &cases {
        let msg = input_err(text);
        assert_at(&msg, text, anchor, words);
    }
}

#[test]
fn zero_normal() {
    // A disk surface.
    let text = with_surface(&edit(
        DISK,
        "normal = [0.0, 0.0, 1.0]",
        "normal = [0.0, 0.0, 0.0]",
    ));
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "normal = ^[0.0, 0.0, 0.0]\nradius = 0.2",
        &["normal", "zero vector"],
    );
    // A detector.
    let text = edit(BASE, "normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]");
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[0.0, 0.0, 0.0]\npoints",
        &["normal", "zero vector"],
    );
    // A disk luminaire.
    let text = edit(
        BASE,
        "normal = [0.0, 0.0, -1.0]",
        "normal = [0.0, 0.0, 0.0]",
    );
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[0.0, 0.0, 0.0]\nradius",
        &["normal", "zero vector"],
    );
}

#[test]
fn non_positive_flux() {
    for bad in ["0.0", "-2.0", "inf"] {
        let text = edit(BASE, "flux = 1.0", &format!("flux = {bad}"));
        let msg = input_err(&text);
        assert_at(
            &msg,
            &text,
            &format!("{bad}\n\n[[detectors]]"),
            &["lamp", "flux", "positive"],
        );
    }
}

#[test]
fn stokes_with_degree_of_polarization_above_one() {
    let text = edit(
        BASE,
        "flux = 1.0",
        "flux = 1.0\nstokes = [1.0, 0.8, 0.6, 0.1]",
    );
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[1.0, 0.8, 0.6, 0.1]",
        &[
            "lamp",
            "stokes",
            "degree of polarization",
            "must not exceed I",
        ],
    );
    // I <= 0 is rejected too.
    let text = edit(
        BASE,
        "flux = 1.0",
        "flux = 1.0\nstokes = [0.0, 0.0, 0.0, 0.0]",
    );
    let msg = input_err(&text);
    assert_at(&msg, &text, "[0.0, 0.0, 0.0, 0.0]", &["stokes", "I > 0"]);
    // A fully polarized state (DoP exactly 1) is allowed and normalized to I = 1.
    let s = load(&edit(
        BASE,
        "flux = 1.0",
        "flux = 1.0\nstokes = [2.0, 1.2, 1.6, 0.0]",
    ))
    .unwrap_or_else(|e| panic!("{e}"));
    let st = s.luminaires[0].stokes;
    assert!(
        (st[0] - 1.0).abs() < 1e-15 && (st[1] - 0.6).abs() < 1e-15 && (st[2] - 0.8).abs() < 1e-15
    );
}

#[test]
fn no_detectors() {
    let cut = BASE.find("[[detectors]]").unwrap();
    let text = &BASE[..cut];
    let msg = input_err(text);
    assert_mentions(&msg, &["no detectors", "[[detectors]]"]);
}

fn mesh_surface(file: &Path, extra: &str) -> String {
    format!(
        "\n[[surfaces]]\nname = \"obj\"\ntype = \"mesh\"\nfile = \"{}\"\nmaterial = \"wall\"\n{extra}",
        file.display()
    )
}

#[test]
fn obj_file_that_cannot_be_read() {
    let missing = data("no_such_mesh.obj");
    assert!(!missing.exists());
    let text = with_surface(&mesh_surface(&missing, ""));
    let msg = input_err(&text);
    let anchor = format!("\"{}\"", missing.display());
    assert_at(
        &msg,
        &text,
        &anchor,
        &["cannot read OBJ file", "no_such_mesh.obj"],
    );
}

#[test]
fn obj_with_a_degenerate_face() {
    let text = with_surface(&mesh_surface(
        &data("degenerate_face.obj"),
        "translate = [0.1, 0.1, 0.2]\n",
    ));
    let msg = input_err(&text);
    let anchor = format!("\"{}\"", data("degenerate_face.obj").display());
    assert_at(
        &msg,
        &text,
        &anchor,
        &["degenerate_face.obj", "face 1", "degenerate"],
    );
}

#[test]
fn detector_behind_a_wall() {
    // Below the floor of the inside-facing room.
    let text = edit(BASE, "[0.25, 0.75, 0.0]", "[0.25, 0.75, -0.1]");
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[detectors]]\nname = \"floor\"",
        &["floor", "outside box 'room'", "behind a wall"],
    );
    // Inside a solid (outside-facing) box that stands in the room.
    let pillar = "\n[[surfaces]]\nname = \"pillar\"\ntype = \"box\"\nmin = [0.6, 0.1, 0.0]\nmax = [0.7, 0.3, 0.5]\nfacing = \"outside\"\nmaterial = \"wall\"\n";
    let inside = "\n[[detectors]]\nname = \"in_pillar\"\ntype = \"points\"\nnormal = [0.0, 0.0, 1.0]\npoints = [[0.65, 0.2, 0.25]]\n";
    load(&with_surface(pillar)).unwrap_or_else(|e| panic!("{e}"));
    let text = format!("{}{inside}", with_surface(pillar));
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[detectors]]\nname = \"in_pillar\"",
        &["in_pillar", "inside the solid box 'pillar'"],
    );
}

#[test]
fn detector_normal_into_the_floor() {
    let text = edit(
        BASE,
        "normal = [0.0, 0.0, 1.0]",
        "normal = [0.0, 0.0, -1.0]",
    );
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[detectors]]\nname = \"floor\"",
        &["floor", "room/z_min", "faces into the surface"],
    );
    // A grid on the floor with edges that make its normal point down.
    let grid = "\n[[detectors]]\nname = \"g\"\ntype = \"grid\"\norigin = [0.0, 0.0, 0.0]\nedge1 = [0.0, 1.0, 0.0]\nedge2 = [1.0, 0.0, 0.0]\ncounts = [2, 2]\n";
    let text = format!("{BASE}{grid}");
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "[[detectors]]\nname = \"g\"",
        &["'g'", "faces into the surface"],
    );
}

#[test]
fn unknown_surface_type() {
    let text = edit(BASE, "type = \"box\"", "type = \"sphere\"");
    let msg = input_err(&text);
    assert_at(
        &msg,
        &text,
        "\"sphere\"",
        &["sphere", "quad, parallelogram, triangle, disk, box, mesh"],
    );
}

// ---------------------------------------------------------------------------------------
// --set overrides
// ---------------------------------------------------------------------------------------

#[test]
fn override_changes_the_value() {
    let s =
        load_with(BASE, &["materials.wall.fresnel_fraction=0.3"]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.materials[0].fresnel_fraction, 0.3);
    assert_eq!(s.materials[0].lambert, 0.5);
    // Several overrides, into an array of tables and into an array.
    let s = load_with(
        BASE,
        &[
            "surfaces.0.divisions=3",
            "detectors.0.points.1.0=0.5",
            "luminaires.0.flux=2.5",
        ],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.patches.len(), 6 * 3 * 3);
    assert_eq!(s.detectors[1].position.x, 0.5);
    assert_eq!(s.luminaires[0].flux, 2.5);
    // A bare word becomes a string.
    let text = format!("{BASE}\n[materials.tile]\nlambert = 0.1\n");
    let s = load_with(&text, &["surfaces.0.material=tile"]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.materials[s.surfaces[0].material].name, "tile");
}

#[test]
fn override_of_a_path_that_does_not_exist() {
    for (o, words) in [
        ("materials.floor.lambert=0.3", &["floor", "wall"][..]),
        ("surfaces.5.divisions=3", &["5", "index from 0 to 0"][..]),
        ("nosuch.key=1", &["nosuch"][..]),
    ] {
        let msg = input_message(load_with(BASE, &[o]), BASE);
        assert!(
            msg.contains(o),
            "the message does not quote the override {o:?}:\n{msg}"
        );
        for w in words {
            assert!(
                msg.contains(w),
                "the message for {o:?} does not mention {w:?}:\n{msg}"
            );
        }
    }
}

#[test]
fn override_with_an_invalid_value_reports_line_and_column() {
    let msg = input_message(
        load_with(BASE, &["materials.wall.fresnel_fraction=1.5"]),
        BASE,
    );
    // The position is that of the value in the file as written.
    assert_at(
        &msg,
        BASE,
        "fresnel_fraction = ^0.2",
        &["fresnel_fraction", "[0, 1]", "1.5"],
    );
}

#[test]
fn override_syntax_errors() {
    for o in ["materials.wall.lambert", "=0.3", "materials..lambert=0.3"] {
        let msg = input_message(load_with(BASE, &[o]), BASE);
        assert!(msg.contains("--set"), "{msg}");
    }
}

// ---------------------------------------------------------------------------------------
// Valid scenes and patch geometry
// ---------------------------------------------------------------------------------------

fn paper_room_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join("paper_room.toml")
}

#[test]
fn paper_room_loads() {
    let path = paper_room_path();
    let s = Scene::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
    // Expected counts from the file itself.
    let v: toml::Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
    let div = v["mesh"]["divisions"].as_integer().unwrap() as usize;
    assert_eq!(s.patches.len(), 6 * div * div);
    assert_eq!(s.surfaces.len(), v["surfaces"].as_array().unwrap().len());
    assert_eq!(
        s.luminaires.len(),
        v["luminaires"].as_array().unwrap().len()
    );
    let mut points = 0;
    for d in v["detectors"].as_array().unwrap() {
        points += match d["type"].as_str().unwrap() {
            "points" => d["points"].as_array().unwrap().len(),
            "grid" => d["counts"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_integer().unwrap() as usize)
                .product(),
            t => panic!("unexpected detector type {t}"),
        };
    }
    assert_eq!(s.detectors.len(), points);
    assert!(rel_close(s.total_area(), 6.0, 1e-12), "{}", s.total_area());
    // The ceiling luminaire is set in the ceiling, and floor detectors lie on the floor.
    assert!(!s.luminaires[0].on_parts.is_empty());
    assert!(s
        .detectors
        .iter()
        .all(|d| d.on_parts.iter().any(|&p| s.parts[p].name == "room/z_min")));
    // Overriding the swept parameter works on the real file.
    let s = Scene::load(&path, &["materials.wall.fresnel_fraction=0.3".to_string()])
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.materials[0].fresnel_fraction, 0.3);
}

#[test]
fn missing_scene_file() {
    let p = data("no_such_scene.toml");
    let msg = match Scene::load(&p, &[]) {
        Err(e) if e.is_input() => e.to_string(),
        other => panic!("expected an input error, got {other:?}"),
    };
    assert!(
        msg.contains("no_such_scene.toml") && msg.contains("cannot read"),
        "{msg}"
    );
}

/// Sum of the patch areas of surface `i`.
fn surface_patch_area(s: &Scene, i: usize) -> f64 {
    s.patches
        .iter()
        .filter(|p| p.surface == i)
        .map(|p| p.area)
        .sum()
}

fn tri_area(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let x = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

/// A scene with one surface of every type, each cut in its own way.
fn all_shapes_scene() -> String {
    let quad = r#"
[[surfaces]]
name = "quad"
type = "quad"
origin = [0.1, 0.2, 0.3]
edge1 = [0.3, 0.1, 0.0]
edge2 = [0.05, 0.2, 0.25]
material = "wall"
divisions = [3, 5]
"#;
    let tri = r#"
[[surfaces]]
name = "tri"
type = "triangle"
vertices = [[0.1, 0.1, 0.9], [0.8, 0.2, 0.7], [0.3, 0.6, 0.8]]
material = "wall"
patch_size = 0.07
"#;
    let disk = r#"
[[surfaces]]
name = "disk"
type = "disk"
center = [0.6, 0.4, 0.2]
normal = [1.0, 2.0, 2.0]
radius = 0.15
material = "wall"
rings = 3
sectors = 10
"#;
    let disk2 = r#"
[[surfaces]]
name = "disk2"
type = "disk"
center = [0.4, 0.6, 0.2]
normal = [0.0, 0.0, 1.0]
radius = 0.1
material = "wall"
patch_size = 0.03
"#;
    let pillar = r#"
[[surfaces]]
name = "pillar"
type = "box"
min = [0.7, 0.7, 0.0]
max = [0.9, 0.85, 0.4]
facing = "outside"
material = "wall"
divisions = 3
"#;
    let mesh = mesh_surface(
        &data("pyramid.obj"),
        "scale = 0.25\nrotate = [0.0, 0.0, 90.0]\ntranslate = [0.5, 0.2, 0.4]\ndivisions = 2\n",
    );
    let mesh2 = edit(
        &mesh_surface(
            &data("pyramid.obj"),
            "scale = [0.1, 0.2, 0.3]\ntranslate = [0.1, 0.6, 0.5]\n",
        ),
        "name = \"obj\"",
        "name = \"obj2\"",
    );
    with_surface(&[quad, tri, disk, disk2, pillar, &mesh, &mesh2].concat())
}

#[test]
fn patch_areas_add_up_to_shape_areas() {
    let s = load(&all_shapes_scene()).unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = s.surfaces.iter().map(|x| x.name.as_str()).collect();
    assert_eq!(
        names,
        ["room", "quad", "tri", "disk", "disk2", "pillar", "obj", "obj2"]
    );
    let e1 = [0.3, 0.1, 0.0];
    let e2 = [0.05, 0.2, 0.25];
    let quad = 2.0 * tri_area([0.0; 3], e1, e2);
    let sqrt5 = 5f64.sqrt();
    // Per-axis scale (0.1, 0.2, 0.3) of the pyramid: base 0.1·0.2; the sides have apex
    // (0.05, 0.1, 0.3) above base edges of length 0.1 (y sides) and 0.2 (x sides).
    let p = |a: [f64; 3], b: [f64; 3]| tri_area(a, b, [0.05, 0.1, 0.3]);
    let pyr2 = 0.1 * 0.2
        + p([0.0, 0.0, 0.0], [0.1, 0.0, 0.0])
        + p([0.1, 0.0, 0.0], [0.1, 0.2, 0.0])
        + p([0.1, 0.2, 0.0], [0.0, 0.2, 0.0])
        + p([0.0, 0.2, 0.0], [0.0, 0.0, 0.0]);
    let expected = [
        6.0,
        quad,
        tri_area([0.1, 0.1, 0.9], [0.8, 0.2, 0.7], [0.3, 0.6, 0.8]),
        std::f64::consts::PI * 0.15 * 0.15,
        std::f64::consts::PI * 0.1 * 0.1,
        2.0 * (0.2 * 0.15 + 0.2 * 0.4 + 0.15 * 0.4),
        0.25 * 0.25 * (1.0 + sqrt5),
        pyr2,
    ];
    let expected_patches = [
        6 * 2 * 2,
        3 * 5,
        // ceil(longest edge / 0.07)² pieces
        {
            let v = [[0.1, 0.1, 0.9], [0.8, 0.2, 0.7], [0.3, 0.6, 0.8]];
            let d = |a: [f64; 3], b: [f64; 3]| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            };
            let l = d(v[0], v[1]).max(d(v[1], v[2])).max(d(v[0], v[2]));
            let n = (l / 0.07).ceil() as usize;
            n * n
        },
        3 * 10,
        0, // from patch_size: not checked by count
        6 * 3 * 3,
        6 * 4,
        6,
    ];
    for (i, (&want, &count)) in expected.iter().zip(&expected_patches).enumerate() {
        let got = surface_patch_area(&s, i);
        assert!(
            rel_close(got, want, 1e-12),
            "surface {}: patch areas sum to {got}, expected {want}",
            names[i]
        );
        let n = s.patches.iter().filter(|p| p.surface == i).count();
        if count > 0 {
            assert_eq!(n, count, "surface {}", names[i]);
        }
        assert!(n >= 1);
        // The parts of the surface tile it as well.
        let parts: f64 = s.parts[s.surfaces[i].parts.clone()]
            .iter()
            .map(|p| p.region.area())
            .sum();
        assert!(
            rel_close(parts, want, 1e-12),
            "surface {}: parts sum to {parts}, expected {want}",
            names[i]
        );
    }
    let total: f64 = expected.iter().sum();
    assert!(rel_close(s.total_area(), total, 1e-12));
}

#[test]
fn mesh_transform_is_scale_then_rotate_then_translate() {
    let s = load(&all_shapes_scene()).unwrap_or_else(|e| panic!("{e}"));
    let i = s.surfaces.iter().position(|x| x.name == "obj").unwrap();
    // Pyramid vertices (x, y, z) → scale 0.25 → rotate 90° about z: (−y, x, z) → translate.
    let map = |x: f64, y: f64, z: f64| [0.5 - 0.25 * y, 0.2 + 0.25 * x, 0.4 + 0.25 * z];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &s.parts[s.surfaces[i].parts.clone()] {
        let (a, b) = p.region.bounds();
        for k in 0..3 {
            lo[k] = lo[k].min(a[k]);
            hi[k] = hi[k].max(b[k]);
        }
    }
    let (wlo, whi) = (map(0.0, 1.0, 0.0), map(1.0, 0.0, 1.0));
    for k in 0..3 {
        assert!(
            (lo[k] - wlo[k]).abs() < 1e-12 && (hi[k] - whi[k]).abs() < 1e-12,
            "bounds {lo:?}..{hi:?}, expected {wlo:?}..{whi:?}"
        );
    }
    // The area-weighted centroid of the patches is the mapped centroid of the surface.
    let area = surface_patch_area(&s, i);
    let c = s
        .patches
        .iter()
        .filter(|p| p.surface == i)
        .fold([0.0; 3], |acc, p| {
            [
                acc[0] + p.centroid.x * p.area,
                acc[1] + p.centroid.y * p.area,
                acc[2] + p.centroid.z * p.area,
            ]
        });
    let c = [c[0] / area, c[1] / area, c[2] / area];
    // Pyramid surface centroid: base (area 1) at (0.5, 0.5, 0); each side (area sqrt(5)/4)
    // has its centroid at height 1/3, so the centroid is (0.5, 0.5, (sqrt5/3)/(1+sqrt5)).
    let sqrt5 = 5f64.sqrt();
    let want = map(0.5, 0.5, (sqrt5 / 3.0) / (1.0 + sqrt5));
    for k in 0..3 {
        assert!(
            (c[k] - want[k]).abs() < 1e-12,
            "centroid {c:?}, expected {want:?}"
        );
    }
    // Outward normals survive the transform: the base faces −z, every other part has nz > 0.
    for p in &s.parts[s.surfaces[i].parts.clone()] {
        let cz = p.region.centroid().z;
        if (cz - 0.4).abs() < 1e-12 {
            assert!((p.normal.z + 1.0).abs() < 1e-12, "{}: {}", p.name, p.normal);
        } else {
            assert!(p.normal.z > 0.0, "{}: {}", p.name, p.normal);
        }
    }
}

#[test]
fn disk_patches_have_nearly_equal_area() {
    let s = load(&all_shapes_scene()).unwrap_or_else(|e| panic!("{e}"));
    for name in ["disk", "disk2"] {
        let i = s.surfaces.iter().position(|x| x.name == name).unwrap();
        let areas: Vec<f64> = s
            .patches
            .iter()
            .filter(|p| p.surface == i)
            .map(|p| p.area)
            .collect();
        assert!(areas.len() >= 4, "{name}: {} patches", areas.len());
        let max = areas.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let min = areas.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            max / min - 1.0 < 1e-9,
            "{name}: patch areas range from {min} to {max}"
        );
    }
    // The default cut of a disk gives equal areas too.
    let s = load(&with_surface(DISK)).unwrap_or_else(|e| panic!("{e}"));
    let areas: Vec<f64> = s
        .patches
        .iter()
        .filter(|p| p.surface == 1)
        .map(|p| p.area)
        .collect();
    assert!(areas.len() >= 4);
    let max = areas.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = areas.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(max / min - 1.0 < 1e-9, "default disk: {min} .. {max}");
}

#[test]
fn patch_normals_are_unit_and_rules_sum_to_area() {
    let s = load(&all_shapes_scene()).unwrap_or_else(|e| panic!("{e}"));
    for (k, p) in s.patches.iter().enumerate() {
        assert!(
            (p.normal.length() - 1.0).abs() < 1e-12,
            "patch {k}: |n| = {}",
            p.normal.length()
        );
        // The patch faces the same way as its part.
        assert!(
            p.normal.dot(s.parts[p.part].normal) > 1.0 - 1e-12,
            "patch {k}"
        );
        assert!(p.area > 0.0);
        assert!(!p.rule.is_empty());
        let w: f64 = p.rule.iter().map(|(_, w)| w).sum();
        assert!(
            rel_close(w, p.area, 1e-12),
            "patch {k}: rule weights {w}, area {}",
            p.area
        );
        assert!(
            p.rule.iter().all(|(_, w)| *w > 0.0),
            "patch {k} has a non-positive weight"
        );
        // Rule points lie on the patch.
        for (q, _) in &p.rule {
            assert!(
                p.region.plane_distance(*q).abs() < 1e-12,
                "patch {k}: rule point off the plane"
            );
            assert!(
                p.region.contains_planar(*q, 1e-9),
                "patch {k}: rule point outside"
            );
        }
        // The centroid lies on the patch and is the rule's centroid.
        let c = p
            .rule
            .iter()
            .fold(glam::DVec3::ZERO, |a, (q, w)| a + *q * *w)
            / w;
        // (The polar rule on sectors is only approximate for the centroid, hence 1e-6.)
        assert!(
            (c - p.centroid).length() < 1e-6 * p.region.diameter(),
            "patch {k}: {c} vs {}",
            p.centroid
        );
        assert!(
            (p.tangent.length() - 1.0).abs() < 1e-12 && p.tangent.dot(p.normal).abs() < 1e-12,
            "patch {k}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Regressions
// ---------------------------------------------------------------------------------------

#[test]
fn disk_rings_and_sectors_out_of_range() {
    for (key, bad) in [
        ("rings", "0"),
        ("sectors", "-3"),
        ("sectors", "0"),
        ("rings", "1000000"),
    ] {
        let text = with_surface(&edit(
            DISK,
            "radius = 0.2\n",
            &format!("radius = 0.2\n{key} = {bad}\n"),
        ));
        let msg = input_err(&text);
        assert_at(
            &msg,
            &text,
            &format!("{key} = ^{bad}"),
            &[key, "from 1 to 100000"],
        );
    }
    let s = load(&with_surface(&edit(
        DISK,
        "radius = 0.2\n",
        "radius = 0.2\nrings = 2\nsectors = 5\n",
    )))
    .unwrap();
    assert_eq!(s.patches.iter().filter(|p| p.surface == 1).count(), 10);
}

#[test]
fn values_of_the_wrong_shape_say_what_is_allowed() {
    let text = edit(BASE, "ior = 1.5", "ior = \"glass\"");
    let msg = input_err(&text);
    assert_at(&msg, &text, "ior = ^\"glass\"", &["[n, k]"]);
    let text = edit(BASE, "ior = 1.5", "ior = [1.5, 0.1, 2.0]");
    let msg = input_err(&text);
    assert_at(&msg, &text, "ior = ^[1.5", &["[n, k]"]);
    let text = edit(BASE, "divisions = 2", "divisions = \"fine\"");
    let msg = input_err(&text);
    assert_at(&msg, &text, "divisions = ^\"fine\"", &["[n1, n2]"]);
    let text = with_surface(&mesh_surface(&data("pyramid.obj"), "scale = \"big\"\n"));
    let msg = input_err(&text);
    assert_at(&msg, &text, "scale = ^\"big\"", &["[sx, sy, sz]"]);
}

/// BASE with a multi-line point list and a detector error (a zero normal) at its end.
fn base_with_late_error() -> String {
    let t = edit(
        BASE,
        "points = [[0.5, 0.5, 0.0], [0.25, 0.75, 0.0]]",
        "points = [\n  [0.5, 0.5, 0.0],\n  [0.25, 0.75, 0.0],\n]",
    );
    format!("{t}\n[[detectors]]\nname = \"late\"\ntype = \"points\"\nnormal = [0.0, 0.0, 0.0]\npoints = [[0.5, 0.5, 0.0]]\n")
}

#[test]
fn override_positions_refer_to_the_file_as_written() {
    let text = base_with_late_error();
    let anchor = "normal = ^[0.0, 0.0, 0.0]";
    // Without overrides.
    assert_at(&input_err(&text), &text, anchor, &["zero vector"]);
    // Replacing a value with one of the same length.
    assert_at(
        &input_message(load_with(&text, &["materials.wall.lambert=0.6"]), &text),
        &text,
        anchor,
        &["zero vector"],
    );
    // Inserting keys that the file does not have (docs/guide/scenes.md's `surfaces.0.divisions`
    // example when the surface has none) adds lines to the edited text.
    let text2 = edit(&text, "divisions = 2\n", "");
    for o in [
        &["surfaces.0.divisions=3"][..],
        &[
            "surfaces.0.divisions=3",
            "materials.wall.exitance=0.0",
            "luminaires.0.stokes=[1, 0, 0, 0]",
        ][..],
        // Replacing a multi-line value by a one-line one removes lines.
        &["detectors.0.points=[[0.5, 0.5, 0.0]]"][..],
        &[
            "detectors.0.points=[[0.5, 0.5, 0.0]]",
            "surfaces.0.divisions=3",
        ][..],
    ] {
        let msg = input_message(load_with(&text2, o), &text2);
        assert_at(&msg, &text2, anchor, &["zero vector"]);
    }
    // CRLF line endings and a missing final newline (which toml_edit normalizes) do not
    // shift positions either.
    for t in [text2.replace('\n', "\r\n"), text2.trim_end().to_string()] {
        let msg = input_message(
            load_with(
                &t,
                &[
                    "detectors.0.points=[[0.5, 0.5, 0.0]]",
                    "surfaces.0.divisions=3",
                ],
            ),
            &t,
        );
        assert_at(&msg, &t, anchor, &["zero vector"]);
    }
    // An invalid value after a line-count change is still found where it is written.
    let msg = input_message(
        load_with(
            &text2,
            &[
                "detectors.0.points=[[0.5, 0.5, 0.0]]",
                "materials.wall.fresnel_fraction=2",
            ],
        ),
        &text2,
    );
    assert_at(
        &msg,
        &text2,
        "fresnel_fraction = ^0.2",
        &["fresnel_fraction", "[0, 1]"],
    );
}

#[test]
fn invalid_inserted_value_is_attributed_to_the_override() {
    // `facing` is not in the file: the error cannot point into it, and must say that the
    // value came from --set rather than name a line that holds something else.
    let msg = input_message(load_with(BASE, &["surfaces.0.facing=sideways"]), BASE);
    assert_mentions(&msg, &["--set", "facing", "sideways"]);
    assert!(
        !msg.starts_with(&format!("{NAME}:1")) && !msg.starts_with(&format!("{NAME}:2")),
        "{msg}"
    );
    let msg = input_message(
        load_with(BASE, &["materials.wall.fresnel_fractoin=0.3"]),
        BASE,
    );
    assert_mentions(&msg, &["--set", "fresnel_fractoin"]);
}

#[test]
fn detector_on_the_edge_of_the_floor_is_allowed() {
    // (0, 0.5, 0) lies on the floor and on the wall x = 0; its normal +z is perpendicular
    // to the wall, so it faces neither into the floor nor into the wall.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/paper_room.toml"
    ))
    .unwrap();
    let text = text.replace("[0.05, 0.5, 0.0]", "[0.0, 0.5, 0.0]");
    let s = polarad::scene::Scene::from_str(&text, std::path::Path::new("edge.toml"), &[])
        .expect("edge detector loads");
    assert_eq!(s.detectors[0].on_parts.len(), 2);
}

#[test]
fn huge_coordinates_are_rejected_with_a_clear_message() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/paper_room.toml"
    ))
    .unwrap();
    let text = text.replace("max = [1.0, 1.0, 1.0]", "max = [1e300, 1.0, 1.0]");
    let e =
        polarad::scene::Scene::from_str(&text, std::path::Path::new("huge.toml"), &[]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with("huge.toml:") && msg.contains("magnitude at most"),
        "{msg}"
    );
}

/// A scene path that is a device (or a FIFO, a directory) is refused before it is read:
/// `/dev/zero` had been read without end (4.3 GB in 5 s), and so had compare's tables.
#[test]
fn a_device_is_refused_as_a_scene_file_and_as_a_table() {
    let e = polarad::scene::Scene::load(std::path::Path::new("/dev/zero"), &[]).unwrap_err();
    let msg = e.to_string();
    assert!(
        e.is_input() && msg.contains("/dev/zero") && msg.contains("regular file"),
        "{msg}"
    );
    let e = polarad::report::compare::read_table(std::path::Path::new("/dev/zero")).unwrap_err();
    assert!(e.to_string().contains("regular file"), "{e}");
}
