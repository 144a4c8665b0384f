"""polarad: polarized radiosity from Python.

Stokes-vector light transport between diffusely reflecting surfaces, solved by a
deterministic patch system (:meth:`Scene.solve`) and by Monte Carlo local estimates
(:meth:`Scene.mc`). Arrays are numpy float64; errors are subclasses of
:class:`PolaradError` carrying the command line's messages.

Example::

    import polarad
    scene = polarad.Scene.load("scenes/paper_room.toml",
                               set={"materials.wall.fresnel_fraction": 0.3})
    det = scene.solve()            # det.stokes: (n, 4)
    mc = scene.mc(walks=200_000)   # mc.stokes, mc.se: (n, 4)
"""

from __future__ import annotations

import os
from typing import Optional, Union

import numpy as np

from ._polarad import (
    FailureError,
    IoError,
    MemoryLimitError,
    NoConvergenceError,
    PolaradError,
    Result,
    Scene,
    SceneError,
    compare_results,
    mueller_nk,
    sweep,
    toml_text,
    version,
)

__all__ = [
    "Scene",
    "Result",
    "mueller",
    "sweep",
    "compare",
    "toml_text",
    "version",
    "PolaradError",
    "SceneError",
    "MemoryLimitError",
    "NoConvergenceError",
    "IoError",
    "FailureError",
]

__version__ = version()


def mueller(
    eta: Union[float, complex],
    cos: "np.typing.ArrayLike",
    fresnel_fraction: Optional[float] = None,
    lambert: Optional[float] = None,
) -> np.ndarray:
    """Mueller matrices of reflection at incidence cosines ``cos``.

    ``eta`` is the refractive index, real (a dielectric) or complex ``n + ik`` (an
    absorbing medium; the sign of ``k`` is irrelevant). Without ``fresnel_fraction`` and
    ``lambert`` this is the Fresnel matrix M_F; with both, the material matrix
    ``a·M_F + (1 − a)·ρ_d·E11`` (a = fresnel_fraction, ρ_d = lambert), as
    ``polarad mueller``. Returns an (m, 4, 4) float64 array, m = number of cosines
    (a scalar ``cos`` gives m = 1). Raises :class:`SceneError` on values out of range.
    """
    z = complex(eta)
    c = np.atleast_1d(np.asarray(cos, dtype=np.float64)).ravel()
    return mueller_nk(z.real, z.imag, c.tolist(), fresnel_fraction, lambert)


def compare(reference, candidate, frame: str = "meridian", pos_tol: float = 1e-5) -> dict:
    """The statistics of ``polarad compare`` as a dict.

    ``reference`` and ``candidate`` are each a :class:`Result`, a result directory (its
    detectors.csv) or a CSV ``x,y,z,I,Q,U,V[,I_se,...][,I_err,...][,nx,ny,nz]``; rows are
    matched by position within ``pos_tol``; ``frame`` is the candidate's Stokes frame
    ("meridian", "flip-u" or "flip-v"). Keys: ``components`` (per I, Q, U, V: n,
    mean_abs_ref, mean_abs_cand, max_abs_z, max_at, max_at_row, rms_diff_pct,
    within_2sigma, chi2, p_value, floored), ``max_abs_z``, ``mean_abs_i``,
    ``sigma_floor``, ``matched``, ``unmatched_reference``, ``unmatched_candidate`` and,
    per matched pair, ``reference_index``, ``candidate_index``, ``diff``, ``sigma``,
    ``z`` ((m, 4) arrays).
    """
    if isinstance(reference, (str, bytes)) or hasattr(reference, "__fspath__"):
        reference = os.fspath(reference)
    if isinstance(candidate, (str, bytes)) or hasattr(candidate, "__fspath__"):
        candidate = os.fspath(candidate)
    return compare_results(reference, candidate, frame, pos_tol)
