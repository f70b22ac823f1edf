"""Scenes on SE(3): a free-flying rod, the hanging garden hose, a closed ring of fluid.

All run ``vibench.models.tube3d`` (unit quaternions for the rotations).  The
rod and the ring are closed and free, so energy, the linear and angular
momentum vectors (and the ring's fluid momentum) are invariants of the
semi-discrete model; the hose is open at its outlet and its energy balance
is the check.  Parameters are dimensionless as in docs/physics.md, sec. 8
(``L = 1``, ``EI = 1``; for tubes ``m + M = 1``, ``beta = M``).
"""

from __future__ import annotations

import functools
from typing import ClassVar, final

import numpy as np
from vibench.cases.tubes import OUTLET_LAW

from vibench._interfaces import AbstractCase, Parameter, Trajectory
from vibench.models.tube3d import SpatialTube

_POS = {"low": 0.0, "low_inclusive": False}


@functools.cache
def _compiled_lie():
    """``exp`` and the segments' rotated strains, compiled: run op by op, each primitive
    of ``vibench._lie`` would be compiled on its own for every shape."""
    import jax

    from vibench import _lie

    return {"exp": jax.jit(_lie.exp), "rotate": jax.jit(_lie.rotate),
            "multiply": jax.jit(_lie.multiply),
            "segments": jax.jit(lambda a, b, g: _lie.rotate(_lie.midpoint(a, b), g))}


def _quaternions(rotvecs: np.ndarray) -> np.ndarray:
    return np.array(_compiled_lie()["exp"](np.asarray(rotvecs, np.float64)))


def _centreline(quat: np.ndarray, h: float, gamma: np.ndarray) -> np.ndarray:
    """Positions whose discrete shear-stretch strain is ``gamma`` (body frame) everywhere."""
    gamma = np.broadcast_to(np.asarray(gamma, np.float64), (len(quat) - 1, 3))
    seg = h * np.asarray(_compiled_lie()["segments"](quat[:-1], quat[1:], gamma))
    return np.concatenate([np.zeros((1, 3)), np.cumsum(seg, axis=0)])


def _rigid_velocity(quat, r, v0, spin):
    """Body angular velocities and node velocities of the rigid motion ``(v0, spin)``."""
    conj = quat * np.array([1.0, -1.0, -1.0, -1.0])
    omega = np.asarray(_compiled_lie()["rotate"](conj, np.broadcast_to(spin, r.shape)))
    return omega, v0 + np.cross(spin, r)


@final
class FreeRod3D(AbstractCase):
    """A free-free rod in space: a bent and twisted helix flying, spinning and unbending.

    Initial shape: constant strains ``Omega = (twist, 0, curvature)``
    (a helical rod, stretched by ``stretch``), centred on its centre of mass;
    velocity: the rigid motion ``(v, spin)`` (spin about a tilted axis) plus a
    bending rate growing along the rod, so that linear and angular momentum
    are both non-zero and the motion is large and fully three-dimensional.
    No gravity, no supports: energy and both momentum vectors are invariants.
    Stiffness as ``free-rod-2d`` (``EA = GA = 1e3``); ``GJ = EI / (1 + 0.3)``
    (a circular section, Poisson ratio 0.3).
    """

    name: ClassVar[str] = "free-rod-3d"
    description: ClassVar[str] = (
        "free-free rod in space, bent, twisted and spinning: energy, linear + angular momentum")
    parameters: ClassVar[dict[str, Parameter]] = {
        "EI": Parameter(1.0, "bending stiffness", **_POS),
        "GJ": Parameter(1.0 / 1.3, "torsional stiffness", **_POS),
        "EA": Parameter(1e3, "axial (stretching) stiffness", **_POS),
        "GA": Parameter(1e3, "shear stiffness", **_POS),
        "rhoA": Parameter(1.0, "mass per length", **_POS),
        "rhoI": Parameter(1e-2, "rotary inertia per length about a diameter (polar: twice)",
                          **_POS),
        "curvature": Parameter(3.0, "initial curvature"),
        "twist": Parameter(2.0, "initial twist (torsion strain)"),
        "stretch": Parameter(0.03, "initial axial strain", low=-0.5, high=1.0),
        "spin": Parameter(2.0, "initial rigid rotation rate (axis (1, 1, 2) / sqrt 6)"),
        "speed": Parameter(0.3, "initial centre-of-mass speed (direction (1, -1, 0.5))"),
        "bend_rate": Parameter(5.0, "initial rate of change of curvature"),
    }
    default_nodes: ClassVar[int] = 16
    min_nodes: ClassVar[int] = 3
    default_dt: ClassVar[float] = 2.5e-4
    default_steps: ClassVar[int] = 10_000
    convergence: ClassVar[dict] = {"nodes": 4, "t_final": 1.0,
                                   "params": {"EA": 10.0, "GA": 10.0, "rhoI": 0.1}}
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy", "momentum"})

    def make_model(self):
        return SpatialTube(self.nodes, "free-free", fluid=False)

    def model_params(self):
        p = self.params
        out = {k: p[k] for k in ("EI", "GJ", "EA", "GA", "rhoA", "rhoI")}
        return {**out, "length": 1.0, "gravity": 0.0, "beta": 0.0, "u": 0.0, "nu": 0.0,
                "chi": 0.0, "volume": 0.0}

    def initial_state(self):
        p, n = self.params, self.nodes
        h = 1.0 / (n - 1)
        s = np.linspace(-0.5, 0.5, n)
        strain = np.array([p["twist"], 0.0, p["curvature"]])
        quat = _quaternions(s[:, None] * strain)
        r = _centreline(quat, h, np.array([1.0 + p["stretch"], 0.0, 0.0]))
        w = np.ones(n)
        w[[0, -1]] = 0.5
        r -= (w[:, None] * r).sum(0) / w.sum()
        axis = np.array([1.0, 1.0, 2.0]) / np.sqrt(6.0)
        direction = np.array([1.0, -1.0, 0.5]) / 1.5
        omega, rdot = _rigid_velocity(quat, r, p["speed"] * direction, p["spin"] * axis)
        omega = omega + p["bend_rate"] * s[:, None] * np.array([0.0, 1.0, 0.3])
        return self.model.state(quat, r, omega, rdot, self.model_params())


_SPECTRA: dict = {}


class _Hose(AbstractCase):
    """Shared set-up of the cantilevered hose on SE(3)."""

    default_nodes: ClassVar[int] = 16
    min_nodes: ClassVar[int] = 4
    max_nodes: ClassVar[int] = 256
    smoke: ClassVar[dict] = {"nodes": 4, "params": {"EA": 1e3, "GA": 1e3, "rhoI": 1e-2}}
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy_balance", "volume"})

    def make_model(self):
        return SpatialTube(self.nodes, "clamped-free", fluid=True,
                           outlet_law=self.params["outlet_law"])

    def model_params(self):
        p = self.params
        out = {k: p[k] for k in ("beta", "u", "EA", "GA", "rhoI", "gravity", "nu", "chi")}
        return {**out, "EI": 1.0, "GJ": 1.0 / 1.3, "rhoA": 1.0 - p["beta"], "length": 1.0,
                "volume": 0.0}

    def deflection(self, s):
        """Initial deflection (y, z) and velocity (y, z) profiles, unit amplitude."""
        raise NotImplementedError

    def initial_state(self):
        m, n = self.model, self.nodes
        s = np.linspace(0.0, 1.0, n)
        (y, z), (vy, vz) = self.deflection(s)
        a = self.params["amplitude"]
        r = np.stack([s, a * y, a * z], axis=1)
        # directors along the centreline: small rotations (slopes) about E3 and -E2
        slope_y, slope_z = (np.gradient(a * c, s, edge_order=2) for c in (y, z))
        quat = _quaternions(np.stack([0.0 * s, -np.arctan(slope_z), np.arctan(slope_y)], axis=1))
        rdot = np.stack([0.0 * s, a * vy, a * vz], axis=1)
        rate_y, rate_z = (np.gradient(a * c, s, edge_order=2) for c in (vy, vz))
        omega = np.stack([0.0 * s, -rate_z, rate_y], axis=1)
        r[0], rdot[0], omega[0], quat[0] = 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0)
        return m.state(quat, r, omega, rdot, self.model_params())

    def energy_scale(self) -> float:
        """Kinetic plus elastic energy of the initial perturbation, flow and gravity off."""
        m, still = self.model, {**self.model_params(), "u": 0.0, "gravity": 0.0}
        q0, v0 = self.initial_state()
        quat, r = m.straight()
        z = np.zeros((self.nodes, 3))
        q, v = m.state(quat, r, z, z, still)
        return self._energy(q0, v0, still) - self._energy(q, v, still)

    @functools.cached_property
    def spectrum(self):
        """Linear theory at this case's nodes and parameters, about the hanging equilibrium."""
        from vibench._stability import FlowSpectrum, LocalChart

        red = self.model.reduced()
        prm = {k: v for k, v in self.model_params().items() if k != "u"}
        key = (red.static_key(), tuple(sorted(prm.items())))
        if key not in _SPECTRA:
            def build():
                quat, r = red.straight()
                z = np.zeros((self.nodes, 3))
                q_star, _ = red.state(quat, r, z, z, {**prm, "u": 0.0})
                chart = LocalChart(red, q_star)
                return FlowSpectrum(chart, {**prm, "u": 0.0}, np.zeros(chart.n_dof),
                                    equilibrium_moves=True)

            _SPECTRA[key] = FlowSpectrum.of_case(self, key, build)
        return _SPECTRA[key]

    def stability(self, count: int = 3) -> dict:
        return self.spectrum.summary(self.params["u"], count)

    def history(self, traj: Trajectory):
        """The centreline per frame: ``case_r{k}_{x,y,z}`` for every node (for the 3-D picture)."""
        if traj.status != "ok":
            return {}
        quat = traj.q[:, : 7 * self.model.moving].reshape(len(traj.t), -1, 7)
        r = np.concatenate([np.zeros((len(traj.t), self.model.first, 3)), quat[:, :, 4:]], axis=1)
        return {f"case_r{k}_{c}": r[:, k, i] for k in range(self.nodes)
                for i, c in enumerate("xyz")}

    def evaluate(self, traj: Trajectory):
        """What the run shows: the flow speed, how far it left the plane, the tip's reach.

        The model's linear theory (its critical speed at these nodes and parameters) is
        a cell of its own (``task = stability``, ``vibench stability``): an SE(3)
        linearization costs 6 to 35 s per node count, more than most runs it would be
        attached to."""
        out = {"case_u": self.params["u"]}
        if traj.status == "ok":
            quat = traj.q[:, : 7 * self.model.moving].reshape(len(traj.t), -1, 7)
            out["case_out_of_plane"] = float(max(np.max(np.abs(quat[:, :, 6])),
                                                 np.max(np.abs(quat[:, :, 1:3]))))
            out["case_tip_amplitude"] = float(np.max(np.linalg.norm(quat[:, -1, 5:], axis=1)))
        return out


_HOSE = {
    "beta": Parameter(0.2, "mass ratio M / (m + M)", low=0.0, high=0.99),
    "EA": Parameter(1e4, "axial stiffness (relative to EI / L^2)", **_POS),
    "GA": Parameter(1e4, "shear stiffness (relative to EI / L^2)", **_POS),
    "rhoI": Parameter(1e-4, "rotary inertia per length (relative to (m + M) L^2)", **_POS),
    "gravity": Parameter(10.0, "gravity (m + M) g L^3 / EI along the hanging tube (E1)",
                         low=0.0, high=1e3),
    "nu": Parameter(0.0, "Poisson ratio of the wall (section narrows as it stretches)",
                    low=0.0, high=0.5),
    "chi": Parameter(0.0, "section lost under bending, A ~ 1 / (1 + chi kappa^2) "
                     "(phenomenological, quadratic; not Brazier's quartic ovalization)",
                     low=0.0, high=10.0),
    "amplitude": Parameter(0.02, "initial tip deflection, in L", low=0.0, high=0.5),
    "outlet_law": OUTLET_LAW,
}


@final
class GardenHose3D(_Hose):
    """The hanging garden hose: a cantilever under gravity discharging fluid, in space.

    Clamped at the top (node 0, pointing along ``E1``, the direction of
    gravity), open at the bottom.  Above the critical flow speed of its own
    linearization (about the hanging, stretched equilibrium) it flutters;
    started with a tip deflection in ``E2`` and a tip velocity in ``E3``
    (``motion = whirl``), the motion is three-dimensional and grows until the
    geometric nonlinearity bounds it (a limit cycle).  ``motion = planar``
    starts it in the ``(E1, E2)`` plane: the in-plane cross-check with
    ``cantilever-flutter`` (set ``gravity = 0`` and that case's stiffnesses).
    Default flow: ``u = 1.2 u_cf`` at the defaults (``u_cf = 6.3178``, 16 nodes,
    from ``vibench stability``; the tests recompute the ratio).  Cosserat
    regularization ``EA = GA = 1e4``, ``rhoI = 1e-4``: the shear-rotation
    frequency ``1e4`` allows steps up to about ``2e-4`` for the schemes that
    are explicit in the strains.  ``nu``, ``chi`` switch on the strain-dependent
    section (the collapsible variant).
    """

    name: ClassVar[str] = "garden-hose-3d"
    description: ClassVar[str] = (
        "hanging cantilever under gravity with flow above its critical speed: 3-D flutter "
        "to a limit cycle")
    parameters: ClassVar[dict[str, Parameter]] = {
        **_HOSE,
        "u": Parameter(7.581, "dimensionless flow speed U L sqrt(M / EI)", low=0.0, high=50.0),
        "motion": Parameter("whirl", "initial data: whirl (3-D) or planar (in the E1-E2 plane)",
                            choices=("whirl", "planar")),
    }
    default_dt: ClassVar[float] = 1e-4
    default_steps: ClassVar[int] = 30_000
    #: the observed temporal order: soft, below its flutter (u_cf = 3.28 at 4 nodes),
    #: whirling from a nonlinear tip deflection
    convergence: ClassVar[dict] = {"nodes": 4, "t_final": 3.5, "params": {
        "EA": 10.0, "GA": 10.0, "rhoI": 0.01, "u": 2.0, "amplitude": 0.1}}
    #: its order ladder (a Dopri8 reference on SE(3) with labels, every scheme) costs
    #: about 40 s of the test session: run by ``nox -s verify``
    slow_checks: ClassVar[frozenset[str]] = frozenset({"temporal_order"})
    #: a smoke row compiles an SE(3) step in 10 to 20 s: the default session checks the
    #: families' representatives (the quick grid's schemes here), verify the others
    representative_checks: ClassVar[frozenset[str]] = frozenset({"row"})

    def deflection(self, s):
        shape = s**2
        if self.params["motion"] == "planar":
            return (shape, 0.0 * s), (0.0 * s, 0.0 * s)
        return (shape, 0.0 * s), (0.0 * s, 10.0 * shape)


@final
class FluidRing(AbstractCase):
    """A closed loop of tube with fluid circulating in it, flying free in space.

    The ring's natural shape is a circle (natural curvature ``2 pi / L``
    about ``E3``; the discrete polygon with unstrained segments).  Initial
    data: the circle deformed out of plane by ``amplitude * cos(2 phi)`` (the
    directors tilted with it, so that the stiff shear modes stay quiet),
    spinning rigidly about a tilted axis, with the
    fluid circulating at the dimensionless speed ``u`` (flux ``u / sqrt(beta)``
    through the undeformed section).  Closed and free: energy, linear and
    angular momentum, and the fluid's momentum ``sum p_psi`` (the relabelling
    symmetry) are invariants; the fluid's total volume is fixed by the
    constraints.  ``nu``, ``chi``: the strain-dependent section.
    """

    name: ClassVar[str] = "fluid-ring"
    description: ClassVar[str] = (
        "closed loop of tube with circulating fluid: energy, angular and fluid momentum")
    parameters: ClassVar[dict[str, Parameter]] = {
        "beta": Parameter(0.3, "mass ratio M / (m + M)", low=0.0, low_inclusive=False,
                          high=0.99),
        "u": Parameter(2.0, "dimensionless circulation speed", low=0.0, high=50.0),
        "EA": Parameter(1e3, "axial stiffness", **_POS),
        "GA": Parameter(1e3, "shear stiffness", **_POS),
        "rhoI": Parameter(1e-3, "rotary inertia per length", **_POS),
        "nu": Parameter(0.0, "Poisson ratio of the wall", low=0.0, high=0.5),
        "chi": Parameter(0.0, "flattening of the section under bending", low=0.0, high=10.0),
        "amplitude": Parameter(0.02, "initial out-of-plane deflection, in L", low=0.0,
                               high=0.2),
        "spin": Parameter(3.0, "initial rigid rotation rate (axis (1, 0, 1) / sqrt 2)"),
    }
    default_nodes: ClassVar[int] = 12
    min_nodes: ClassVar[int] = 6
    max_nodes: ClassVar[int] = 256
    default_dt: ClassVar[float] = 2.5e-4
    default_steps: ClassVar[int] = 10_000
    smoke: ClassVar[dict] = {"nodes": 6, "params": {}}
    #: its energy check (22 000 steps of every symplectic scheme on SE(3) with labels,
    #: about 45 s of the test session) runs with ``nox -s verify``; the default session
    #: keeps a 10 000-step run of spacetime-vi's invariants (tests/test_spatial.py)
    slow_checks: ClassVar[frozenset[str]] = frozenset({"conservation"})
    #: as the garden hose's: the other members' smoke rows with ``nox -s verify``
    representative_checks: ClassVar[frozenset[str]] = frozenset({"row"})
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy", "momentum", "volume"})

    def make_model(self):
        return SpatialTube(self.nodes, "ring", fluid=True)

    def _shape(self):
        n, a = self.nodes, self.params["amplitude"]
        h = 1.0 / n
        radius = h / (2.0 * np.sin(np.pi / n))  # the polygon with unstrained segments
        phi = 2.0 * np.pi * np.arange(n) / n
        r = radius * np.stack([np.cos(phi), np.sin(phi), 0.0 * phi], axis=1)
        r[:, 2] = a * np.cos(2.0 * phi)
        # directors: the tangent of the circle, tilted with the out-of-plane slope
        slope = -2.0 * a * np.sin(2.0 * phi) / radius
        quat = _quaternions(np.stack([0.0 * phi, 0.0 * phi, phi + np.pi / 2], axis=1))
        tilt = _quaternions(np.stack([0.0 * phi, -np.arctan(slope), 0.0 * phi], axis=1))
        return np.asarray(_compiled_lie()["multiply"](quat, tilt)), r

    def _base_params(self):
        p = self.params
        return {"beta": p["beta"], "u": 0.0, "EA": p["EA"], "GA": p["GA"], "rhoI": p["rhoI"],
                "nu": p["nu"], "chi": p["chi"], "EI": 1.0, "GJ": 1.0 / 1.3,
                "rhoA": 1.0 - p["beta"], "length": 1.0, "gravity": 0.0}

    @functools.cached_property
    def _volume(self) -> float:
        import jax.numpy as jnp

        from vibench._compiled import jitted

        quat, r = self._shape()
        prm = {k: jnp.asarray(v, jnp.float64) for k, v in self._base_params().items()}
        return float(np.sum(jitted(self.model, "volumes")(quat, r, prm)) / self.nodes)

    def model_params(self):
        # the circulation enters through the label rates, not a prescribed inflow (u = 0)
        return {**self._base_params(), "volume": self._volume}

    def energy_scale(self) -> float:
        """Kinetic (spin) plus elastic energy of the initial state with the circulation
        stopped, relative to the undeformed ring at rest (its natural shape)."""
        prm, still = self.model_params(), self.initial_state(circulation=False)
        circle = FluidRing(self.nodes, **{**self.params, "amplitude": 0.0})
        quat, r = circle._shape()
        z = np.zeros((self.nodes, 3))
        q, v = self.model.state(quat, r, z, z, prm)
        return self._energy(*still, prm) - self._energy(q, v, prm)

    def initial_state(self, circulation: bool = True):
        quat, r = self._shape()
        w = np.ones(self.nodes)
        r = r - (w[:, None] * r).sum(0) / w.sum()
        axis = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)
        omega, rdot = _rigid_velocity(quat, r, np.zeros(3), self.params["spin"] * axis)
        flux = self.params["u"] / np.sqrt(self.params["beta"]) if circulation else 0.0
        return self.model.state(quat, r, omega, rdot, self.model_params(), label_rate=-flux)
