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
