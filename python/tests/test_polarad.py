"""Tests of the Python binding: against the command line's outputs (to the last digit),
errors, shapes and dtypes, progress, and Ctrl-C.

The command line is the release binary of the repository root (built by ci.sh with
`cargo build --release`; set POLARAD_BIN to use another). The scenes are the paper room
cut coarsely (mesh.divisions=4) so the suite stays short on two cores.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import polarad

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenes" / "paper_room.toml"
COARSE = {"mesh.divisions": 4, "materials.wall.fresnel_fraction": 0.3}
COARSE_ARGS = [f"{k}={v}" for k, v in COARSE.items()]


def polarad_bin() -> Path:
    b = Path(os.environ.get("POLARAD_BIN", ROOT / "target" / "release" / "polarad"))
    if not b.exists():
        pytest.skip(f"{b} not built (cargo build --release at the repository root)")
    return b


def run_cli(*args: str) -> None:
    subprocess.run([str(polarad_bin()), "--quiet", *args], check=True, capture_output=True)


def read_detectors(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = lambda names: np.array([[float(r[c]) for c in names] for r in rows], dtype=np.float64)
    return rows, cols


@pytest.fixture(scope="module")
def scene() -> polarad.Scene:
    return polarad.Scene.load(PAPER, set=COARSE)


@pytest.fixture(scope="module")
def solved(scene):
    return scene.solve()


# ---------------------------------------------------------------------------------------
# The bindings against the command line, to the last digit
# ---------------------------------------------------------------------------------------


def test_solve_matches_cli(tmp_path, solved, scene):
    out = tmp_path / "solve"
    run_cli("solve", str(PAPER), *sum((["--set", a] for a in COARSE_ARGS), []), "--out", str(out))
    rows, cols = read_detectors(out / "detectors.csv")
    assert [r["name"] for r in rows] == solved.names
    assert np.array_equal(cols(["x", "y", "z"]), solved.positions)
    assert np.array_equal(cols(["I", "Q", "U", "V"]), solved.stokes)
    # The radiosity of every patch too.
    with open(out / "patches.csv", newline="") as f:
        prow = list(csv.DictReader(f))
    b = np.array([[float(r[c]) for c in ("B_I", "B_Q", "B_U", "B_V")] for r in prow])
    assert np.array_equal(b, solved.patches["B"])
    assert solved.summary["iterations"] > 0
    assert solved.summary["overrides"] == scene.overrides


def test_target_err_and_auto_match_cli(tmp_path):
    # The glowing wall (lit past a block): `auto` takes the hierarchical method there,
    # and a target the default levels meet stops after them, in both front ends alike.
    glow = ROOT / "tests" / "fixtures" / "glowing_wall.toml"
    out = tmp_path / "target"
    run_cli("solve", str(glow), "--target-err", "1e-2", "--out", str(out))
    s = polarad.Scene.load(glow)
    r = s.solve(target_err=1e-2)
    rows, cols = read_detectors(out / "detectors.csv")
    assert np.array_equal(cols(["I", "Q", "U", "V"]), r.stokes)
    assert np.array_equal(cols(["I_err", "Q_err", "U_err", "V_err"]), r.err)
    t = r.summary["error_target"]
    assert t["reached"] is True and t["stopped_by"] == "reached" and len(t["levels"]) == 2
    auto = s.solve()
    assert auto.method == "hierarchical"
    assert np.array_equal(auto.stokes, r.stokes)


def test_hierarchical_solve_matches_cli(tmp_path, scene):
    out = tmp_path / "hier"
    run_cli(
        "solve", str(PAPER), *sum((["--set", a] for a in COARSE_ARGS), []),
        "--method", "hierarchical", "--eps", "1e-3", "--out", str(out),
    )
    h = scene.solve(method="hierarchical", eps=1e-3)
    rows, cols = read_detectors(out / "detectors.csv")
    assert [r["name"] for r in rows] == h.names
    assert np.array_equal(cols(["I", "Q", "U", "V"]), h.stokes)
    assert np.array_equal(cols(["I_err", "Q_err", "U_err", "V_err"]), h.err)
    assert h.se is None and h.err.shape == (len(scene), 4) and h.err.dtype == np.float64
    with open(out / "patches.csv", newline="") as f:
        prow = list(csv.DictReader(f))
    b = np.array([[float(r[c]) for c in ("B_I", "B_Q", "B_U", "B_V")] for r in prow])
    assert np.array_equal(b, h.patches["B"])
    assert h.method == "hierarchical"
    assert h.summary["method"] == "hierarchical" and h.summary["solver"] == "jacobi"
    assert h.summary["hierarchical"]["eps"] == 1e-3
    assert h.summary["hierarchical"]["leaves"] * 4 == h.summary["unknowns"]


@pytest.mark.parametrize(
    "kw",
    [
        dict(walks=20_000, seed=7, mode="continuous", estimator="forward"),
        dict(walks=3_000, seed=3, mode="patches", estimator="combined", scalar=True),
    ],
)
def test_mc_matches_cli(tmp_path, scene, kw):
    out = tmp_path / "mc"
    args = ["mc", str(PAPER), *sum((["--set", a] for a in COARSE_ARGS), [])]
    args += ["--walks", str(kw["walks"]), "--seed", str(kw["seed"]), "--mode", kw["mode"]]
    args += ["--estimator", kw["estimator"], "--out", str(out)]
    if kw.get("scalar"):
        args.append("--scalar")
    run_cli(*args)
    _, cols = read_detectors(out / "detectors.csv")
    r = scene.mc(threads=1, **kw)  # the same numbers on any number of threads
    assert np.array_equal(cols(["I", "Q", "U", "V"]), r.stokes)
    assert np.array_equal(cols(["I_se", "Q_se", "U_se", "V_se"]), r.se)
    assert r.summary["walks"] == kw["walks"] and r.summary["seed"] == kw["seed"]


def test_mueller_matches_cli():
    b = polarad_bin()
    cos = [1.0, 0.8, 0.5, 0.1]
    for eta, extra, kw in [
        (1.5, [], {}),
        (1.5 + 2.0j, ["--k", "2"], {}),
        (1.5, ["--fresnel-fraction", "0.3", "--lambert", "0.5"], dict(fresnel_fraction=0.3, lambert=0.5)),
    ]:
        text = subprocess.run(
            [str(b), "mueller", "--eta", "1.5", *extra, "--cos", ",".join(map(str, cos))],
            check=True, capture_output=True, text=True,
        ).stdout
        rows = list(csv.reader(text.splitlines()))[1:]
        cli = np.array([[float(x) for x in r[1:]] for r in rows]).reshape(-1, 4, 4)
        m = polarad.mueller(eta, cos, **kw)
        assert m.shape == (4, 4, 4) and m.dtype == np.float64
        # The command line prints 9 decimals.
        assert np.allclose(m, cli, rtol=0, atol=5e-10)


# ---------------------------------------------------------------------------------------
# Shapes, dtypes and the rest of the surface
# ---------------------------------------------------------------------------------------


def test_shapes_and_dtypes(scene, solved):
    n = len(scene)
    p = len(scene.patches["area"])
    assert n == 411 and p == 6 * 4 * 4
    for a, shape in [
        (scene.positions, (n, 3)),
        (scene.normals, (n, 3)),
        (solved.stokes, (n, 4)),
        (solved.positions, (n, 3)),
        (solved.patches["centroid"], (p, 3)),
        (solved.patches["normal"], (p, 3)),
        (solved.patches["area"], (p,)),
        (solved.patches["B"], (p, 4)),
    ]:
        assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == shape
    # The dense solve carries its error columns (docs/model.md eq. 73), as detectors.csv.
    assert solved.se is None and solved.err.shape == (n, 4) and solved.err.dtype == np.float64
    assert solved.method == "dense"
    assert len(solved.names) == n and set(solved.names) == {"floor_line", "floor_grid"}
    assert scene.detector_sets == {"floor_line": (0, 11), "floor_grid": (11, 411)}
    assert isinstance(solved.summary, dict)
    assert "floor_line" in solved.summary["detector_sets"]
    assert "patches" in scene.summary() and "floor_line" in scene.summary()
    line = solved.select("floor_line")
    assert line["stokes"].shape == (11, 4) and line["index"] == list(range(11))
    r = scene.mc(walks=2_000)
    assert r.se.shape == (n, 4) and r.se.dtype == np.float64 and r.err is r.se
    assert "B" not in r.patches
    assert polarad.mueller(1.5, 0.5).shape == (1, 4, 4)


def test_from_dict_equals_load(scene, solved):
    d = {
        "mesh": {"divisions": 4},
        "materials": {"wall": {"lambert": 0.5, "fresnel_fraction": 0.3, "ior": 1.5}},
        "surfaces": [
            {"name": "room", "type": "box", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0],
             "facing": "inside", "material": "wall"}
        ],
        "luminaires": [
            {"name": "ceiling_disk", "type": "disk", "center": [0.5, 0.5, 1.0],
             "normal": [0.0, 0.0, -1.0], "radius": 0.05, "flux": 1.0}
        ],
        "detectors": [
            {"name": "floor_line", "type": "points", "normal": [0.0, 0.0, 1.0],
             "points": [p.tolist() for p in scene.positions[:11]]},
        ],
    }
    s = polarad.Scene.from_dict(d)
    r = s.solve()
    assert np.array_equal(r.stokes, solved.stokes[:11])
    assert "[[surfaces]]" in polarad.toml_text(d)


def test_sweep(scene):
    r = polarad.sweep(PAPER, "materials.wall.fresnel_fraction=0:0.2:0.1", set={"mesh.divisions": 3},
                      transport="both")
    assert r["value"].tolist() == [0.0, 0.0, 0.1, 0.1, 0.2, 0.2]
    assert r["transport"][:2] == ["polarized", "scalar"]
    assert r["stokes"].shape == (6, 411, 4) and r["se"] is None
    assert r["B"].shape == (6, 54, 4)
    m = polarad.sweep(PAPER, "materials.wall.lambert=0.4:0.5:0.1", set={"mesh.divisions": 3},
                      method="mc", walks=1_000)
    assert m["stokes"].shape == (2, 411, 4) and m["se"].shape == (2, 411, 4)


def test_progress_callback(scene):
    calls = []
    scene.mc(walks=50_000, threads=1, progress=lambda *a: calls.append(a))
    assert calls, "the callback was never called"
    phase, done, total, status = calls[-1]
    assert phase == "mc" and done == total == 50_000 and isinstance(status, str)


def test_callback_exception_stops_the_run(scene):
    def boom(*_):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        scene.mc(walks=5_000_000, threads=1, progress=boom)


# ---------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------


def test_bad_scene_file_has_file_line_col(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("lambert = 0.5", "lambert = 1.7"))
    with pytest.raises(polarad.SceneError) as ei:
        polarad.Scene.load(bad)
    e = ei.value
    line = next(i for i, l in enumerate(bad.read_text().splitlines(), 1) if "lambert = 1.7" in l)
    assert str(e).startswith(f"{bad}:{line}:")
    assert e.file == str(bad) and e.line == line and e.col >= 1
    assert isinstance(e, polarad.PolaradError)
    # The same message as the command line.
    cli = subprocess.run([str(polarad_bin()), "check", str(bad)], capture_output=True, text=True)
    assert cli.returncode == 2 and str(e) in cli.stderr


def test_syntax_error_and_missing_file(tmp_path):
    with pytest.raises(polarad.SceneError, match=r"^s\.toml:2:\d+: "):
        polarad.Scene.from_str("[mesh]\ndivisions = = 3\n", "s.toml")
    with pytest.raises(polarad.SceneError, match="cannot read the scene file"):
        polarad.Scene.load(tmp_path / "absent.toml")
    with pytest.raises(polarad.SceneError):
        polarad.Scene.load(PAPER, set={"materials.wall.nonsense": 1})
    with pytest.raises(polarad.SceneError, match="fresnel_fraction"):
        polarad.Scene.load(PAPER, set={"materials.wall.fresnel_fraction": 2.0})


def test_bad_arguments(scene):
    with pytest.raises(polarad.SceneError, match="unknown solver 'nope'"):
        scene.solve(solver="nope")
    with pytest.raises(polarad.SceneError, match="tol"):
        scene.solve(tol=0.0)
    with pytest.raises(polarad.SceneError, match="unknown method 'sparse'; choose one of: auto, dense, hierarchical"):
        scene.solve(method="sparse")
    with pytest.raises(polarad.SceneError, match="lu needs a dense matrix"):
        scene.solve(method="hierarchical", solver="lu")
    with pytest.raises(polarad.SceneError, match="eps applies only"):
        scene.solve(method="dense", eps=1e-3)
    with pytest.raises(polarad.SceneError, match="target_err refines a hierarchical solve"):
        scene.solve(method="dense", target_err=1e-3)
    with pytest.raises(polarad.SceneError, match="target_err must lie in"):
        scene.solve(target_err=0.0)
    with pytest.raises(polarad.SceneError, match="max_seconds limits a target_err solve"):
        scene.solve(max_seconds=10.0)
    with pytest.raises(polarad.SceneError, match="eps must lie in"):
        scene.solve(method="hierarchical", eps=0.5)
    with pytest.raises(polarad.SceneError, match="mode"):
        scene.mc(walks=10, mode="sideways")
    with pytest.raises(polarad.SceneError, match="estimator"):
        scene.mc(walks=10, estimator="backward")
    with pytest.raises(polarad.SceneError, match="walks"):
        scene.mc(walks=0)
    with pytest.raises(polarad.SceneError, match="standard errors need at least 2 walks"):
        scene.mc(walks=1)
    with pytest.raises(polarad.SceneError, match="threads"):
        scene.mc(walks=10, threads=0)
    with pytest.raises(polarad.SceneError, match=r"cos"):
        polarad.mueller(1.5, [1.2])
    with pytest.raises(polarad.SceneError, match="eta"):
        polarad.mueller(-1.0, [0.5])
    with pytest.raises(polarad.SceneError):
        polarad.mueller(1.5, [0.5], fresnel_fraction=0.3)
    with pytest.raises(polarad.SceneError, match="START:STOP:STEP"):
        polarad.sweep(PAPER, "materials.wall.lambert=0:1")


def test_no_convergence_error(scene):
    with pytest.raises(polarad.NoConvergenceError) as ei:
        scene.solve(solver="jacobi", tol=1e-300)
    e = ei.value
    assert isinstance(e, polarad.PolaradError) and e.solver == "jacobi" and e.iterations > 0


def test_exception_hierarchy():
    for cls in (polarad.SceneError, polarad.MemoryLimitError, polarad.NoConvergenceError,
                polarad.IoError, polarad.FailureError):
        assert issubclass(cls, polarad.PolaradError) and issubclass(cls, Exception)


# ---------------------------------------------------------------------------------------
# Ctrl-C
# ---------------------------------------------------------------------------------------


def test_ctrl_c_stops_a_long_mc():
    code = textwrap.dedent(
        f"""
        import signal, sys, polarad
        # A child started from a shell's background job inherits SIGINT ignored (and then
        # Python installs no handler): take the default handler, so the test does not
        # depend on how it was launched.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        s = polarad.Scene.load({str(PAPER)!r}, set={COARSE!r})
        print("ready", flush=True)
        try:
            s.mc(walks=10**11)
        except KeyboardInterrupt:
            print("KeyboardInterrupt", flush=True)
            sys.exit(130)
        print("finished", flush=True)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("the run did not stop within 10 s of SIGINT")
    elapsed = time.monotonic() - t0
    assert p.returncode == 130, (out, err)
    assert "KeyboardInterrupt" in out
    assert elapsed < 10


def test_ctrl_c_stops_a_dense_assembly():
    # 2400 patches with Fresnel walls: the assembly alone takes ~30 s on two cores, so SIGINT lands in it.
    code = textwrap.dedent(
        f"""
        import signal, sys, polarad
        # A child started from a shell's background job inherits SIGINT ignored (and then
        # Python installs no handler): take the default handler, so the test does not
        # depend on how it was launched.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        s = polarad.Scene.load({str(PAPER)!r}, set={{"mesh.divisions": 20, "materials.wall.fresnel_fraction": 0.5}})
        phases = []
        def cb(phase, done, total, status):
            if not phases or phases[-1] != phase:
                phases.append(phase)
                print("phase", phase, flush=True)
        try:
            s.solve(progress=cb)
        except KeyboardInterrupt:
            print("KeyboardInterrupt", phases, flush=True)
            sys.exit(130)
        print("finished", flush=True)
        """
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "phase assembly"
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("the assembly did not stop within 10 s of SIGINT")
    assert p.returncode == 130, (out, err)
    assert "KeyboardInterrupt ['assembly']" in out, out


# ---------------------------------------------------------------------------------------
# compare
# ---------------------------------------------------------------------------------------


def test_compare(tmp_path, scene, solved):
    mc = scene.mc(walks=20_000, seed=7)
    c = polarad.compare(solved, mc)
    assert c["matched"] == len(scene) and set(c["components"]) == {"I", "Q", "U", "V"}
    assert c["z"].shape == (len(scene), 4) and c["z"].dtype == np.float64
    # The same statistics as the command line on the same two result directories.
    out_d, out_m = tmp_path / "d", tmp_path / "m"
    sets = sum((["--set", a] for a in COARSE_ARGS), [])
    run_cli("solve", str(PAPER), *sets, "--out", str(out_d))
    run_cli("mc", str(PAPER), *sets, "--walks", "20000", "--seed", "7", "--out", str(out_m))
    f = polarad.compare(out_d, out_m)
    for k in "IQUV":
        for key in ("chi2", "max_abs_z", "rms_diff_pct", "p_value", "within_2sigma"):
            assert f["components"][k][key] == c["components"][k][key], (k, key)
    assert np.array_equal(f["z"], c["z"])
    with pytest.raises(polarad.SceneError, match="frame"):
        polarad.compare(solved, mc, frame="sideways")
    with pytest.raises(polarad.PolaradError):
        polarad.compare(tmp_path / "absent.csv", mc)
