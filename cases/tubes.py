"""Planar tubes conveying fluid: the cantilever, supported pipes, a collapsible tube.

All three run the planar garden-hose model (``vibench.models.tube2d``) in the
dimensionless scaling of docs/physics.md, sec. 8 (``L = 1``, ``EI = 1``, ``m + M =
1``, ``beta = M``, ``u = U sqrt(M)``), with the Cosserat regularization stated
here: ``EA = GA = 1e5`` and rotary inertia ``rhoI = 1e-5``.  Softer values
move the spectrum away from Euler-Bernoulli's (at 64 nodes ``EA = GA = 1e4``,
``rhoI = 1e-4`` puts ``u_cf`` 0.25% low at ``beta = 0.2``, and the
shear-rotation modes near ``sqrt(GA / rhoI)`` flutter first at ``beta >=
0.5``); these values put every reference of that section within 0.2%.  They also set
the stiff time scale: the shear-rotation frequency ``sqrt(GA / rhoI) = 1e5``
bounds the step of every scheme that is explicit in the strains.

The linear theory of each case is the linearization of the same semi-discrete
model (``vibench.stability``): growth rates measured in a run are compared with
the eigenvalues at the run's own nodes and parameters, and the classical
references with the limit.
"""

from __future__ import annotations

import functools
from typing import ClassVar

import numpy as np

from vibench._interfaces import AbstractCase, Parameter, Trajectory
from vibench.models.tube2d import OUTLET_LAWS, PlanarTube

_POS = {"low": 0.0, "low_inclusive": False}
_COMMON = {
    "beta": Parameter(0.2, "mass ratio M / (m + M)", low=0.0, high=0.99),
    "EA": Parameter(1e5, "axial stiffness (relative to EI / L^2)", **_POS),
    "GA": Parameter(1e5, "shear stiffness (relative to EI / L^2)", **_POS),
    "rhoI": Parameter(1e-5, "rotary inertia per length (relative to (m + M) L^2)", **_POS),
    "amplitude": Parameter(1e-3, "initial lateral deflection (tip or mid-span), in L",
                           low=0.0, high=0.5),
}


#: an open outlet's law (``vibench.models.tube2d``: Benjamin's force and the outlet
#: pressure from the prescribed flow or from the model's own outflow)
OUTLET_LAW = Parameter("outflow", "Benjamin's force and outlet pressure from the "
                       "prescribed flow or the model's own outflow", choices=OUTLET_LAWS)

_SPECTRA: dict = {}
_VELOCITIES: dict = {}


class _TubeCase(AbstractCase):
    """Shared set-up: supports, initial deflection, linear theory, diagnostics."""

    default_nodes: ClassVar[int] = 16
    min_nodes: ClassVar[int] = 4
    max_nodes: ClassVar[int] = 512
    default_dt: ClassVar[float] = 1e-5
    default_steps: ClassVar[int] = 10_000
    inlet: ClassVar[str] = "clamped"
    smoke: ClassVar[dict] = {"nodes": 5, "params": {"EA": 1e3, "GA": 1e3, "rhoI": 1e-2}}

    def outlet(self) -> str:
        return "free"

    def make_model(self):
        return PlanarTube(self.nodes, self.inlet, self.outlet(),
                          outlet_law=self.params.get("outlet_law", OUTLET_LAW.default))

    def model_params(self):
        p = self.params
        return {"beta": p["beta"], "u": p["u"], "EA": p["EA"], "GA": p["GA"],
                "rhoI": p["rhoI"], "nu": p.get("nu", 0.0)}

    def shape(self, s: np.ndarray) -> np.ndarray:
        """Initial lateral deflection, unit amplitude."""
        return s**2

    def initial_state(self):
        """At rest, deflected by ``amplitude * shape(s)`` and stretched by ``stretch`` (if any)."""
        m = self.model
        g = m.straight()
        s = g[:, 1].copy()
        g[:, 1] = s * (1.0 + self.params.get("stretch", 0.0))
        y = self.params["amplitude"] * self.shape(s)
        g[:, 2] = y
        g[:, 0] = np.arctan(np.gradient(y, s, edge_order=2))
        return m.state(g, np.zeros_like(g), self.model_params())

    def energy_scale(self) -> float:
        """Kinetic plus elastic energy of the initial perturbation, the flow stopped (u = 0)."""
        m, still = self.model, {**self.model_params(), "u": 0.0}
        q0, v0 = self.initial_state()
        q, v = m.state(m.straight(), np.zeros((self.nodes, 3)), still)
        return self._energy(q0, v0, still) - self._energy(q, v, still)

    @functools.cached_property
    def spectrum(self):
        """The linear theory of this case at its nodes and parameters (shared by instances)."""
        from vibench._stability import FlowSpectrum

        red = self.model.reduced()
        prm = {k: v for k, v in self.model_params().items() if k != "u"}  # u: exact in it
        key = (red.static_key(), tuple(sorted(prm.items())))
        if key not in _SPECTRA:
            q0 = red.straight().reshape(-1)[red.free_index]
            _SPECTRA[key] = FlowSpectrum.of_case(
                self, key, lambda: FlowSpectrum(red, {**prm, "u": 0.0}, q0))
        return _SPECTRA[key]

    def stability(self, count: int = 3) -> dict:
        return self.spectrum.summary(self.params["u"], count)

    def evaluate(self, traj: Trajectory):
        st = self.stability()
        out = {"case_u": self.params["u"], "case_u_critical": st["u_critical"],
               "case_kind": st["kind"], "case_growth_rate_theory": st["growth_rate"],
               "case_growth_rate_measured": None}
        if traj.status == "ok" and len(traj.t) > 16 and self.params["amplitude"] > 0:
            out["case_growth_rate_measured"] = self.modal_growth(traj)
        return out

    def modal_growth(self, traj: Trajectory) -> float:
        """Growth rate of the theory's slowest mode as the run advances it.

        The run's state (tube coordinates and velocities, relative to the
        straight tube) is projected on the left eigenvector ``w`` of the mode
        that ``stability()`` calls leading; other modes drop out by
        biorthogonality, so the least-squares slope of ``log |w^H x(t)|`` is the
        rate at which the scheme itself grows or damps that mode (a fit of
        exponentials to one coordinate mixes neighbouring modes).
        """
        import jax
        import jax.numpy as jnp
        import scipy.linalg

        from vibench._jax import jit
        from vibench._stability import leading_index

        fs, u = self.spectrum, self.params["u"]
        ev, left = scipy.linalg.eig(fs.companion(u), left=True, right=False)
        slow = np.argsort(np.abs(ev))[: 2 * 6]
        w = left[:, slow[leading_index(ev[slow])]]
        model, n = self.model, fs.n
        prm = {k: jnp.asarray(x, jnp.float64) for k, x in self.model_params().items()}
        key = model.static_key()
        if key not in _VELOCITIES:
            _VELOCITIES[key] = jit(jax.vmap(model.velocity, in_axes=(0, 0, None)))
        vel = _VELOCITIES[key](traj.q, traj.p, prm)
        q_eq = model.straight().reshape(-1)[model.free_index]
        x = np.concatenate([traj.q[:, :n] - q_eq, np.asarray(vel)[:, :n]], axis=1)
        amp = np.abs(x @ w.conj())
        keep = amp > 0
        return float(np.polyfit(traj.t[keep], np.log(amp[keep]), 1)[0])

    def probe(self) -> int:
        """Index in q of the lateral deflection that the growth rate is measured on."""
        return int(self.model.transverse_index()[-1])


class CantileverFlutter(_TubeCase):
    name: ClassVar[str] = "cantilever-flutter"
    description: ClassVar[str] = (
        "clamped-free pipe discharging fluid (Benjamin's open end): flutter at u_cf(beta)"
    )
    parameters: ClassVar[dict[str, Parameter]] = {
        **_COMMON, "u": Parameter(5.0, "dimensionless flow speed U L sqrt(M / EI)",
                                  low=0.0, high=50.0),
        "outlet_law": OUTLET_LAW}
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy_balance", "volume"})
    #: the observed temporal order: soft, below its flutter (u_cf = 1.18 at 5 nodes), a
    #: nonlinear tip deflection
    convergence: ClassVar[dict] = {"nodes": 5, "t_final": 2.0, "params": {
        "EA": 10.0, "GA": 10.0, "rhoI": 0.03, "u": 1.0, "amplitude": 0.1}}


class SupportedPipe(_TubeCase):
    name: ClassVar[str] = "supported-pipe"
    description: ClassVar[str] = (
        "pipe supported at both ends (closed, gyroscopic): divergence at u = pi, 2 pi"
    )
    ENDS: ClassVar[tuple[str, ...]] = ("pinned-pinned", "clamped-clamped", "clamped-pinned")
    parameters: ClassVar[dict[str, Parameter]] = {
        **_COMMON,
        "u": Parameter(2.0, "dimensionless flow speed U L sqrt(M / EI)", low=0.0, high=50.0),
        "ends": Parameter("pinned-pinned", "supports at inlet-outlet", choices=ENDS),
    }
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy", "volume"})

    @property
    def inlet(self) -> str:  # type: ignore[override]
        return self.params["ends"].split("-")[0]

    def outlet(self) -> str:
        return self.params["ends"].split("-")[1]

    def shape(self, s):
        return {"pinned-pinned": np.sin(np.pi * s), "clamped-clamped": np.sin(np.pi * s) ** 2,
                "clamped-pinned": np.sin(np.pi * s) * s}[self.params["ends"]]

    def probe(self) -> int:
        idx = self.model.transverse_index()
        return int(idx[len(idx) // 2])


class CollapsibleTube(_TubeCase):
    name: ClassVar[str] = "collapsible-tube"
    description: ClassVar[str] = (
        "soft cantilever whose section narrows as it stretches: volume conservation"
    )
    parameters: ClassVar[dict[str, Parameter]] = {
        **_COMMON,
        "EA": Parameter(1e2, "axial stiffness (soft: large stretching)", **_POS),
        "GA": Parameter(1e3, "shear stiffness", **_POS),
        "rhoI": Parameter(1e-3, "rotary inertia per length", **_POS),
        "beta": Parameter(0.5, "mass ratio M / (m + M)", low=0.0, high=0.99),
        "u": Parameter(2.0, "dimensionless flow speed", low=0.0, high=50.0),
        "nu": Parameter(0.3, "Poisson ratio of the wall: A = A0 |Gamma|^(-2 nu)",
                        low=0.0, high=0.5),
        "stretch": Parameter(0.05, "initial uniform axial strain", low=-0.5, high=0.5),
        "amplitude": Parameter(0.05, "initial tip deflection, in L", low=0.0, high=0.5),
        "outlet_law": OUTLET_LAW,
    }
    default_dt: ClassVar[float] = 1e-4
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy_balance", "volume"})
    #: the observed temporal order: soft, with its own flow, section and stretch
    convergence: ClassVar[dict] = {"nodes": 5, "t_final": 2.0,
                                   "params": {"EA": 10.0, "GA": 10.0, "rhoI": 0.03}}

    def evaluate(self, traj: Trajectory):
        return {"case_nu": self.params["nu"]}
