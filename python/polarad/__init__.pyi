"""Type stubs of polarad (the Rust extension polarad._polarad and its Python wrapper)."""

from os import PathLike
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

StrPath = Union[str, "PathLike[str]"]
#: `set=`: {"materials.wall.fresnel_fraction": 0.3} or ["materials.wall.fresnel_fraction=0.3"].
Overrides = Union[Mapping[str, Any], Sequence[str], None]
#: `progress(phase, done, total, status)`, called a few times a second from the calling thread.
ProgressCallback = Callable[[str, int, int, str], Any]

class PolaradError(Exception):
    """Base class of every error polarad raises (its message is the command line's)."""

class SceneError(PolaradError):
    """Bad input: a malformed or out-of-range scene or a bad argument.

    For a scene file the message is ``file:line:col: ...`` and ``file``, ``line``,
    ``col`` are set; for an argument they are None.
    """

    file: Optional[str]
    line: Optional[int]
    col: Optional[int]

class MemoryLimitError(PolaradError):
    """The dense system would need more memory than allowed (bytes)."""

    needed: int
    available: int

class NoConvergenceError(PolaradError):
    """An iterative solver stopped above its tolerance."""

    solver: str
    iterations: int
    residual: float

class IoError(PolaradError):
    """Reading or writing a file failed."""

    path: str

class FailureError(PolaradError):
    """Any other failure of the library (an internal panic included)."""

class Result:
    """The detectors' Stokes irradiance of a solve or a Monte Carlo run."""

    method: str
    """"dense", "hierarchical" or "mc"."""
    stokes: npt.NDArray[np.float64]
    """(n, 4): I, Q, U, V at each detector, in its incidence frames."""
    se: Optional[npt.NDArray[np.float64]]
    """(n, 4) standard errors (Monte Carlo), else None."""
    err: Optional[npt.NDArray[np.float64]]
    """The error estimate where there is one: ``se`` for Monte Carlo, the I_err..V_err
    columns for hierarchical, None for dense."""
    positions: npt.NDArray[np.float64]
    """(n, 3) detector positions."""
    names: List[str]
    """The detector set's name of each detector."""
    patches: Dict[str, Any]
    """centroid (p, 3), normal (p, 3), area (p,), surface and part (lists of str), and
    B (p, 4), the Stokes radiosity, for deterministic solves."""
    summary: Dict[str, Any]
    """The run's record, as the command line's summary.json."""
    def select(self, name: str) -> Dict[str, Any]:
        """The rows of detector set ``name``: dict of stokes, se, positions, index."""
    def __len__(self) -> int: ...

class Scene:
    """A validated scene (docs/reference/scene-format.md)."""

    @staticmethod
    def load(path: StrPath, set: Overrides = None) -> "Scene":
        """Reads and validates a scene file, with ``set`` overrides (like ``--set``).

        Raises SceneError (``file:line:col: ...``).
        """
    @staticmethod
    def from_str(text: str, path: StrPath = "<string>", set: Overrides = None) -> "Scene":
        """Parses TOML text; ``path`` names it in messages and anchors relative paths."""
    @staticmethod
    def from_dict(d: Mapping[str, Any], path: StrPath = "<dict>", set: Overrides = None) -> "Scene":
        """Builds a scene from a dict of the TOML's structure (written as TOML, then parsed)."""
    def summary(self) -> str:
        """A short human-readable summary (what ``polarad check`` prints)."""
    @property
    def source(self) -> str:
        """The scene's file (or the name given to from_str / from_dict)."""
    @property
    def overrides(self) -> List[str]:
        """The ``PATH=VALUE`` overrides applied."""
    @property
    def positions(self) -> npt.NDArray[np.float64]:
        """(n, 3) detector positions, in file order."""
    @property
    def normals(self) -> npt.NDArray[np.float64]:
        """(n, 3) detector normals."""
    @property
    def names(self) -> List[str]:
        """The detector set's name of each detector."""
    @property
    def detector_sets(self) -> Dict[str, Tuple[int, int]]:
        """{name: (start, stop)}: each set's slice of the detectors."""
    @property
    def patches(self) -> Dict[str, Any]:
        """centroid (p, 3), normal (p, 3), area (p,), surface and part names."""
    def __len__(self) -> int:
        """The number of detectors."""
    def solve(
        self,
        method: str = "dense",
        solver: Optional[str] = None,
        tol: float = 1e-10,
        scalar: bool = False,
        eps: Optional[float] = None,
        progress: Optional[ProgressCallback] = None,
    ) -> Result:
        """The deterministic solve (``polarad solve``).

        ``method``: "dense" (uniform patches) or "hierarchical" (refined to ``eps``,
        default 1e-4, as ``polarad solve --method hierarchical``; ``err`` then holds the
        I_err..V_err columns and ``patches["B"]`` the per-patch means of the leaves).
        ``solver``: "lu", "jacobi", "gauss-seidel", "bicgstab", "gmres", ... (default
        "gauss-seidel" for dense, "jacobi" for hierarchical; "lu" only with dense);
        ``tol``: relative residual; ``scalar``: intensity-only transport. Releases the
        GIL; Ctrl-C raises KeyboardInterrupt (also during the assembly). Raises
        SceneError, MemoryLimitError, NoConvergenceError.
        """
    def mc(
        self,
        walks: int = 1_000_000,
        seed: int = 1,
        threads: Optional[int] = None,
        mode: str = "continuous",
        estimator: str = "forward",
        scalar: bool = False,
        progress: Optional[ProgressCallback] = None,
    ) -> Result:
        """Monte Carlo local estimates (``polarad mc``), with standard errors ``se``.

        The same seed and walks give the same numbers on any number of threads and as
        the command line. ``mode``: "continuous" or "patches"; ``estimator``:
        "forward", "adjoint" or "combined". Releases the GIL; Ctrl-C raises
        KeyboardInterrupt.
        """

def mueller(
    eta: Union[float, complex],
    cos: npt.ArrayLike,
    fresnel_fraction: Optional[float] = None,
    lambert: Optional[float] = None,
) -> npt.NDArray[np.float64]:
    """(m, 4, 4) Mueller matrices: Fresnel at index ``eta`` (n or n + ik), or the
    material matrix a·M_F + (1 − a)·ρ_d·E11 with ``fresnel_fraction`` and ``lambert``."""

def mueller_nk(
    n: float,
    k: float,
    cos: Sequence[float],
    fresnel_fraction: Optional[float] = None,
    lambert: Optional[float] = None,
) -> npt.NDArray[np.float64]:
    """``mueller`` with the index as its real and imaginary parts."""

def sweep(
    path: StrPath,
    sweep: str,
    set: Overrides = None,
    method: str = "dense",
    transport: str = "polarized",
    solver: str = "gauss-seidel",
    tol: float = 1e-10,
    walks: int = 100_000,
    seed: int = 1,
    threads: Optional[int] = None,
    mode: str = "continuous",
    estimator: str = "forward",
    progress: Optional[ProgressCallback] = None,
) -> Dict[str, Any]:
    """A parameter sweep (``polarad sweep``), ``sweep`` = "PATH=START:STOP:STEP".

    ``method``: "dense" or "mc"; ``transport``: "polarized", "scalar" or "both".
    Returns value (m,), transport (list), stokes (m, n, 4), se (m, n, 4) or None,
    B (m, p, 4) or None, positions (n, 3), names, path.
    """

def compare(
    reference: Union[Result, StrPath],
    candidate: Union[Result, StrPath],
    frame: str = "meridian",
    pos_tol: float = 1e-5,
) -> Dict[str, Any]:
    """The statistics of ``polarad compare`` as a dict (see the docstring)."""

def compare_results(
    reference: Union[Result, str],
    candidate: Union[Result, str],
    frame: str = "meridian",
    pos_tol: float = 1e-5,
) -> Dict[str, Any]:
    """``compare`` without the path conversion."""

def toml_text(d: Mapping[str, Any]) -> str:
    """The TOML text that Scene.from_dict(d) parses."""

def version() -> str:
    """The version of the polarad library the module was built from."""
