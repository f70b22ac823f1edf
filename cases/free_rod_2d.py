"""free-rod-2d: a free-free planar Cosserat rod in large-amplitude motion.

No gravity, no supports: a closed system whose energy, linear momentum and
angular momentum are invariants of the semi-discrete model (docs/physics.md,
sec. 5).
Initial data: a circular arc of total turning ``curvature * length`` stretched
by ``stretch``, flying with velocity ``(vx, vy)``, spinning rigidly at ``spin``
about its centre of mass and unbending at rate ``bend_rate``; linear and
angular momentum are both non-zero, so relative errors mean something.

Parameters are dimensionless (``L = 1``, ``EI = 1``, ``rhoA = 1``); the
lowest free-free bending mode has ``omega = 22.37`` (``(4.730)^2``).  With
``EA = GA = 1e3`` the rod is moderately stiff: the highest discrete frequency
at 32 nodes is about 2e3, so explicit methods need ``dt < ~1e-3``.
"""

from __future__ import annotations

from typing import ClassVar, final

import numpy as np

from vibench._interfaces import AbstractCase, Parameter
from vibench.models import PlanarRod

_POS = {"low": 0.0, "low_inclusive": False}


@final
class FreeRod2D(AbstractCase):
    name: ClassVar[str] = "free-rod-2d"
    description: ClassVar[str] = (
        "free-free planar rod, large bending and stretching: energy, linear + angular momentum"
    )
    parameters: ClassVar[dict[str, Parameter]] = {
        "length": Parameter(1.0, "rod length L", **_POS),
        "EI": Parameter(1.0, "bending stiffness", **_POS),
        "EA": Parameter(1e3, "axial (stretching) stiffness", **_POS),
        "GA": Parameter(1e3, "shear stiffness", **_POS),
        "rhoA": Parameter(1.0, "mass per length", **_POS),
        "rhoI": Parameter(1e-2, "rotary inertia per length", **_POS),
        "curvature": Parameter(3.0, "initial curvature of the arc"),
        "stretch": Parameter(0.03, "initial axial strain", low=-0.5, high=1.0),
        "vx": Parameter(0.3, "initial centre-of-mass velocity, x"),
        "vy": Parameter(-0.2, "initial centre-of-mass velocity, y"),
        "spin": Parameter(2.0, "initial rigid rotation rate about the centre of mass"),
        "bend_rate": Parameter(5.0, "initial rate of change of curvature"),
    }
    default_nodes: ClassVar[int] = 32
    min_nodes: ClassVar[int] = 3
    default_dt: ClassVar[float] = 2.5e-4
    default_steps: ClassVar[int] = 20_000
    #: a smooth, mildly stiff setup on which the observed temporal order is measured
    convergence: ClassVar[dict] = {"nodes": 5, "t_final": 2.0,
                                   "params": {"EA": 10.0, "GA": 10.0, "rhoI": 0.1}}
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy", "momentum"})

    def make_model(self):
        return PlanarRod(self.nodes)

    def model_params(self):
        keys = ("length", "EI", "EA", "GA", "rhoA", "rhoI")
        return {k: self.params[k] for k in keys}

    def initial_state(self):
        p, n = self.params, self.nodes
        h = p["length"] / (n - 1)
        s = np.linspace(0.0, p["length"], n) - 0.5 * p["length"]
        theta = p["curvature"] * s
        mid = 0.5 * (theta[1:] + theta[:-1])
        seg = h * (1.0 + p["stretch"]) * np.stack([np.cos(mid), np.sin(mid)], axis=1)
        r = np.concatenate([np.zeros((1, 2)), np.cumsum(seg, axis=0)])
        w = np.ones(n)
        w[[0, -1]] = 0.5
        r -= (w[:, None] * r).sum(0) / w.sum()
        vel = np.array([p["vx"], p["vy"]]) + p["spin"] * np.stack([-r[:, 1], r[:, 0]], axis=1)
        theta_dot = p["spin"] + p["bend_rate"] * s
        q = np.column_stack([theta, r]).reshape(-1)
        v = np.column_stack([theta_dot, vel]).reshape(-1)
        return q, v
