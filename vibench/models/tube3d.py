"""The garden hose on SE(3): a geometrically exact rod conveying fluid, in space.

Nodes ``s_0 .. s_N-1``; node ``i`` carries a rotation ``Lambda_i`` (a unit
quaternion) and a position ``r_i``, the configuration space is
``(SO(3) x R^3)^N`` (docs/physics.md, sec. 3), and velocities are
left-trivialized: body angular velocities ``omega_i = (Lambda_i^-1
Lambda_dot_i)^v`` and the nodes' velocities ``r_dot_i``.  The temporal
retraction is the Cayley map (``vibench._lie``).  Spatial strains of
segment ``i`` (between nodes ``i`` and ``i + 1``):

    Omega_i = log(Lambda_i^-1 Lambda_i+1)^v / h - Omega0
    Gamma_i = Lambda_i+1/2^T (r_i+1 - r_i) / h,    Lambda_i+1/2 the geodesic midpoint

(the centred strains of ``rod2d``, to which they reduce in the plane: there
``log`` is the difference of angles; ``Omega0`` is a natural curvature, zero
but for the ring).  Energies:

    T = sum_i w_i h [ 1/2 rhoA |r_dot_i|^2 + 1/2 omega_i . diag(2 rhoI, rhoI, rhoI) omega_i ]
    V = sum_i h/2 [ GJ Omega_1^2 + EI (Omega_2^2 + Omega_3^2)
                    + EA (Gamma_1 - 1)^2 + GA (Gamma_2^2 + Gamma_3^2) ] - gravity . r (masses)

Fluid (as in ``tube2d``, whose docstring derives each term): labels at the
nodes, one volume constraint per segment with its multiplier carried by the
schemes, ``Q_i = F_i = A(Omega_i, Gamma_i) |Gamma_i|``, with the area law

    A = A0 |Gamma|^(-2 nu) / (1 + chi (Omega_2^2 + Omega_3^2))

``nu``: the wall's Poisson ratio (a stretched tube narrows); ``chi``: a
phenomenological loss of section under bending, quadratic in the curvature.
It is not Brazier's ovalization: a thin wall that keeps its perimeter and
flattens to an ellipse of semi-axes ``a (1 -+ zeta)``, with ``zeta`` of order
``kappa^2`` (Brazier 1927), loses area ``pi a^2 zeta^2``, of order ``kappa^4``;
the quadratic law stands for a compliant section (a wall that gives under the
bending pressure), a modelling choice of this suite.  ``nu = chi = 0`` is a
constant section.  Kinetic energy
of the fluid: lumped, at the segment's mean relative speed; its coefficients
``rho = beta``, ``rho U = sqrt(beta) u``, ``rho U^2 = u^2`` (docs/physics.md, sec. 8).

Configurations (``ends``):

- ``free-free``: a free-flying rod, no fluid (or with it); closed, with the
  SE(3) momentum maps: linear ``sum p_r`` and angular ``sum r x p_r +
  Lambda pi``.
- ``clamped-free``: the cantilever; node 0 clamped at the origin along
  ``E1``; the outlet open, with Benjamin's force ``-rho Phi_L (r_dot_L + w_L
  d1_L)`` by Lagrange-d'Alembert and the ambient outlet pressure, by the outlet
  law of ``tube2d`` (``outflow``, the default, or ``prescribed``).  Gravity
  ``gamma E1`` (the tube hangs along ``E1``) acts on tube and fluid.
- ``ring``: a closed loop, ``N`` nodes and ``N`` segments (node ``N`` is node
  0), natural curvature ``2 pi / L`` about ``E3``, fluid circulating with no
  inlet: labels ``psi_0 .. psi_N-1`` with ``psi_N = psi_0 + V`` (``V`` the
  fluid's volume).  Closed and free: energy, both momentum maps and the
  fluid's momentum ``sum_k p_psi_k`` (the relabelling symmetry ``psi -> psi +
  c``).  The labels grow as the fluid circulates, and the constraints'
  round-off with them (``eps |psi| / h``): the Newton test allows for it.

``labels=False`` (cantilever only) gives the reduced model (labels solved
from the constraint), which the linear stability tool uses.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from vibench import _lie
from vibench._interfaces import AbstractModel
from vibench.models.tube2d import OUTLET_LAWS, _outflow, flow_coefficients

ENDS = ("free-free", "clamped-free", "ring")
E1 = np.array([1.0, 0.0, 0.0])


class SpatialTube(AbstractModel):
    kind: ClassVar[str] = "lagrangian"
    lie: ClassVar[bool] = True

    def __init__(self, nodes: int, ends: str = "clamped-free", fluid: bool = True,
                 labels: bool = True, outlet_law: str = "outflow"):
        if ends not in ENDS:
            raise ValueError(f"ends in {ENDS}; got {ends!r}")
        if outlet_law not in OUTLET_LAWS:
            raise ValueError(f"outlet_law in {OUTLET_LAWS}; got {outlet_law!r}")
        self.outlet_law = outlet_law
        if not labels and ends != "clamped-free":
            raise ValueError("the reduced (label-free) model is the cantilever's")
        self.nodes, self.ends, self.fluid = int(nodes), ends, bool(fluid)
        self.labels = bool(labels) and self.fluid
        self.first = 1 if ends == "clamped-free" else 0  # node 0 of the cantilever is fixed
        self.moving = self.nodes - self.first
        self.segments = self.nodes if ends == "ring" else self.nodes - 1
        self.n_labels = (self.nodes - self.first) if self.labels else 0

    # --- sizes and layout -----------------------------------------------------
    @property
    def closed(self) -> bool:  # type: ignore[override]
        return not (self.ends == "clamped-free" and self.fluid)

    @property
    def free(self) -> bool:  # type: ignore[override]
        return self.ends != "clamped-free"

    @property
    def momentum_linear(self) -> bool:  # type: ignore[override]
        return not self.fluid

    @property
    def n_dof(self) -> int:
        return 6 * self.moving + self.n_labels

    @property
    def n_coords(self) -> int:
        return 7 * self.moving + self.n_labels

    def static_key(self) -> tuple:
        return (type(self).__name__, self.nodes, self.ends, self.fluid, self.labels,
                self.outlet_law)

    def h(self, prm):
        return prm["length"] / self.segments

    def blocks(self):
        """Node k: its 6 velocities, its label, the multiplier of segment k - 1.

        (Cantilever: of the moving nodes, node j + 1 ends segment j.)  The ring
        couples node N-1 back to node 0; folded, it is block-tridiagonal all
        the same: block j holds nodes j and N-1-j, so every segment joins
        nodes of the same or of neighbouring blocks.
        """
        if self.fluid and not self.labels:
            return None  # the eliminated labels are cumulative sums: dense coupling
        n6 = 6 * self.moving

        def node(j):
            row = list(range(6 * j, 6 * j + 6))
            if self.labels:  # label j; multiplier of the segment ending at it
                seg = (j - 1) % self.segments if self.ends == "ring" else j
                row += [n6 + j, self.n_dof + seg]
            return row

        if self.ends != "ring":
            return np.array([node(j) for j in range(self.moving)])
        n = self.nodes
        rows = [node(j) + node(n - 1 - j) for j in range(n // 2)]
        if n % 2:
            middle = node(n // 2)
            rows.append(middle + [-1] * (len(rows[0]) - len(middle)))
        return np.array(rows)

    def _split(self, q, width):
        rod = q[: width * self.moving].reshape(self.moving, width)
        return rod, q[width * self.moving:]

    # --- the group: Cayley retraction, its inverse, rates, ad* ----------------
    def retract(self, q, x):
        g, lab = self._split(q, 7)
        d, dl = self._split(x, 6)
        quat = _lie.multiply(g[:, :4], _lie.cayley(d[:, :3]))
        return jnp.concatenate([jnp.concatenate([quat, g[:, 4:] + d[:, 3:]], axis=1).reshape(-1),
                                lab + dl])

    def local(self, q0, q1):
        g0, l0 = self._split(q0, 7)
        g1, l1 = self._split(q1, 7)
        rot = _lie.cayley_inverse(_lie.multiply(_lie.conjugate(g0[:, :4]), g1[:, :4]))
        return jnp.concatenate([jnp.concatenate([rot, g1[:, 4:] - g0[:, 4:]], axis=1).reshape(-1),
                                l1 - l0])

    def midpoint(self, q0, q1):
        g0, l0 = self._split(q0, 7)
        g1, l1 = self._split(q1, 7)
        quat = _lie.midpoint(g0[:, :4], g1[:, :4])
        pos = 0.5 * (g0[:, 4:] + g1[:, 4:])
        return jnp.concatenate([jnp.concatenate([quat, pos], axis=1).reshape(-1),
                                0.5 * (l0 + l1)])

    def q_rate(self, q, v):
        g, _ = self._split(q, 7)
        w, lab_rate = self._split(v, 6)
        omega = jnp.concatenate([jnp.zeros((self.moving, 1)), w[:, :3]], axis=1)
        quat_rate = 0.5 * _lie.multiply(g[:, :4], omega)
        return jnp.concatenate([jnp.concatenate([quat_rate, w[:, 3:]], axis=1).reshape(-1),
                                lab_rate])

    def coadjoint(self, v, p):
        w, _ = self._split(v, 6)
        m, _ = self._split(p, 6)
        torque = jnp.cross(m[:, :3], w[:, :3])  # ad*_omega pi = pi x omega
        out = jnp.concatenate([torque, jnp.zeros_like(torque)], axis=1).reshape(-1)
        return jnp.concatenate([out, jnp.zeros(self.n_labels)])

    def rotation_coordinates(self) -> np.ndarray:
        """Each moving node's quaternion (the first four of its seven coordinates)."""
        out = np.zeros(self.n_coords, dtype=bool)
        out[: 7 * self.moving] = np.arange(7 * self.moving) % 7 < 4
        return out

    def rotation_drift(self, q):
        g, _ = self._split(q, 7)
        return jnp.max(jnp.abs(jnp.linalg.norm(g[:, :4], axis=1) - 1.0))

    def coordinate_size(self, q):
        g, lab = self._split(q, 7)
        rot = jnp.linalg.norm(g[:, :4], axis=1, keepdims=True) * jnp.ones((1, 3))
        rod = jnp.concatenate([rot, jnp.abs(g[:, 4:])], axis=1).reshape(-1)
        return jnp.concatenate([rod, jnp.abs(lab)])

    # --- configuration --------------------------------------------------------
    def nodes_of(self, q):
        """All nodes' quaternions (N, 4) and positions (N, 3); the clamped node fixed."""
        g, _ = self._split(q, 7)
        if self.first:
            g = jnp.concatenate([jnp.array([[1.0, 0, 0, 0, 0, 0, 0]]), g])
        return g[:, :4], g[:, 4:]

    def rates_of(self, v):
        """All nodes' body angular velocities (N, 3) and velocities (N, 3)."""
        w, _ = self._split(v, 6)
        if self.first:
            w = jnp.concatenate([jnp.zeros((1, 6)), w])
        return w[:, :3], w[:, 3:]

    def _next(self, x):
        """Each segment's far-end node values."""
        return jnp.roll(x, -1, axis=0) if self.ends == "ring" else x[1:]

    def _near(self, x):
        return x if self.ends == "ring" else x[:-1]

    def natural_curvature(self, prm):
        k = 2.0 * jnp.pi / prm["length"] if self.ends == "ring" else 0.0
        return jnp.array([0.0, 0.0, 1.0]) * k

    def strains(self, quat, r, prm):
        h = self.h(prm)
        q0, q1 = self._near(quat), self._next(quat)
        omega = _lie.log(_lie.multiply(_lie.conjugate(q0), q1)) / h - self.natural_curvature(prm)
        mid = _lie.midpoint(q0, q1)
        gamma = _lie.rotate(_lie.conjugate(mid), self._next(r) - self._near(r)) / h
        return omega, gamma

    def weights(self):
        w = np.ones(self.nodes)
        if self.ends != "ring":
            w[[0, -1]] = 0.5
        return jnp.asarray(w)

    def section(self, omega, stretch, prm):
        """Area law A(Omega, |Gamma|) = A0 |Gamma|^(-2 nu) / (1 + chi |Omega_bending|^2):
        Poisson narrowing and the phenomenological quadratic bending loss (module
        docstring: not Brazier's, which is quartic)."""
        bend2 = jnp.sum(omega[:, 1:] ** 2, axis=1)
        return stretch ** (-2.0 * prm["nu"]) / (1.0 + prm["chi"] * bend2)

    def volumes(self, quat, r, prm):
        """F_i = A |Gamma_i|: fluid volume per reference length the shape allows."""
        return self._volumes(*self.strains(quat, r, prm), prm)

    def _volumes(self, omega, gamma, prm):
        stretch = jnp.linalg.norm(gamma, axis=1)
        return self.section(omega, stretch, prm) * stretch

    def potential(self, quat, r, prm):
        return self._potential(*self.strains(quat, r, prm), prm)

    def _potential(self, omega, gamma, prm):
        # stiffnesses per strain component: one product and sum, not a slice per component
        bending = jnp.stack([prm["GJ"], prm["EI"], prm["EI"]])
        shear = jnp.stack([prm["EA"], prm["GA"], prm["GA"]])
        stretch = gamma - jnp.asarray(E1)
        return 0.5 * self.h(prm) * (jnp.sum(omega**2 * bending) + jnp.sum(stretch**2 * shear))

    # --- fluid ----------------------------------------------------------------
    def _fluid_state(self, q, v, quat, r, omega_dot, rdot, prm):
        """Segment volumes Q_i and mean label rates of each segment."""
        h = self.h(prm)
        _, lab = self._split(q, 7)
        _, lab_rate = self._split(v, 6)
        if self.ends == "ring":
            psi = self._ring_labels(lab, prm)
            rate = jnp.concatenate([lab_rate, lab_rate[:1]])
        elif self.labels:
            psi = jnp.concatenate([jnp.zeros(1), lab])
            rate = jnp.concatenate([jnp.zeros(1), lab_rate])
        else:  # reduced: labels from the constraint, rates from its time derivative
            tangent = self.rates_to_tangent(omega_dot, rdot)
            big_q, fdot = self.q_jvp(lambda qq: self.volumes(*self.nodes_of(qq), prm), q,
                                     tangent)
            rate = jnp.concatenate([jnp.zeros(1), h * jnp.cumsum(fdot)])
            return big_q, 0.5 * (rate[1:] + rate[:-1])
        return (psi[1:] - psi[:-1]) / h, 0.5 * (rate[1:] + rate[:-1])

    def rates_to_tangent(self, omega, rdot):
        w = jnp.concatenate([omega, rdot], axis=1)[self.first:].reshape(-1)
        return jnp.concatenate([w, jnp.zeros(self.n_labels)])

    def _coefficients(self, prm):
        return flow_coefficients(prm)

    def lagrangian(self, q, v, prm):
        """The Lagrangian, traced once per model shape in a process (``jitted``): every
        derivative the schemes, the invariants and the linear theory take starts from the
        same trace instead of tracing the strains again."""
        from vibench._compiled import jitted

        return jitted(self, "_lagrangian")(q, v, prm)

    def _lagrangian(self, q, v, prm):
        quat, r = self.nodes_of(q)
        omega, rdot = self.rates_of(v)
        h, w = self.h(prm), self.weights()
        rdot2 = jnp.sum(rdot**2, axis=1)
        spin = jnp.sum(omega**2 * jnp.array([2.0, 1.0, 1.0]), axis=1)
        kinetic = 0.5 * h * jnp.sum(w * (prm["rhoA"] * rdot2 + prm["rhoI"] * spin))
        gravity = prm["gravity"] * h * jnp.sum(w * prm["rhoA"] * r[:, 0])
        # the strains once, for the elastic energy and the outlet's pressure term
        strains = self.strains(quat, r, prm)
        out = kinetic + gravity - self._potential(*strains, prm)
        if not self.fluid:
            return out
        rho, rho_u, rho_u2 = self._coefficients(prm)
        big_q, dbar = self._fluid_state(q, v, quat, r, omega, rdot, prm)
        gam = (self._next(r) - self._near(r)) / h
        vbar = 0.5 * (self._near(rdot) + self._next(rdot))
        flux_rho = rho_u - rho * dbar  # rho Phi_i
        flux2_rho = rho_u2 - 2.0 * rho_u * dbar + rho * dbar**2  # rho Phi_i^2
        near2, next2 = self._near(rdot2), self._next(rdot2)
        fluid = h * jnp.sum(0.25 * rho * big_q * (near2 + next2)
                            + flux_rho * jnp.sum(gam * vbar, axis=1)
                            + 0.5 * flux2_rho * jnp.sum(gam**2, axis=1) / big_q)
        x_mid = 0.5 * (self._near(r)[:, 0] + self._next(r)[:, 0])
        fluid_weight = prm["gravity"] * h * jnp.sum(rho * big_q * x_mid)
        outlet_pressure = 0.5 * rho_u2 * h * jnp.sum(self._volumes(*strains, prm))
        return out + fluid + fluid_weight + outlet_pressure

    @property
    def constrained(self) -> bool:  # type: ignore[override]
        return self.labels

    def constraints(self, q, prm):
        if not self.labels:
            return None
        quat, r = self.nodes_of(q)
        h = self.h(prm)
        _, lab = self._split(q, 7)
        if self.ends == "ring":
            psi = self._ring_labels(lab, prm)
        else:
            psi = jnp.concatenate([jnp.zeros(1), lab])
        return (psi[1:] - psi[:-1]) / h - self.volumes(quat, r, prm)

    def _ring_labels(self, lab, prm):
        """``psi_0 .. psi_N`` with ``psi_N = psi_0 + V``."""
        return jnp.concatenate([lab, lab[:1] + prm["volume"]])

    def outflow(self, q, v, prm):
        """``(rho Phi_L, rho Phi_L w_L, p_L)`` at the outlet by the outlet law
        (``vibench.models.tube2d.PlanarTube.outflow``)."""
        rho, rho_u, rho_u2 = self._coefficients(prm)
        if self.outlet_law == "prescribed":
            return rho_u, rho_u2, 0.5 * rho_u2
        quat, r = self.nodes_of(q)
        h = self.h(prm)
        if self.labels:
            _, lab = self._split(q, 7)
            _, lab_rate = self._split(v, 6)
            big_q = (lab[-1] - (lab[-2] if self.n_labels > 1 else 0.0)) / h
            rate = lab_rate[-1]
        else:  # the labels from the constraint, their rates from its time derivative
            omega, rdot = self.rates_of(v)
            vols, fdot = self.q_jvp(lambda qq: self.volumes(*self.nodes_of(qq), prm), q,
                                    self.rates_to_tangent(omega, rdot))
            big_q, rate = vols[-1], h * jnp.sum(fdot)
        stretch = jnp.linalg.norm(r[-1] - r[-2]) / h
        return _outflow(rho, rho_u, rho_u2, rate, big_q / stretch)

    def outlet_force(self, q, v, prm):
        """Benjamin's force on the outlet node (spatial vector)."""
        quat, _ = self.nodes_of(q)
        _, rdot = self.rates_of(v)
        flux, momentum, _ = self.outflow(q, v, prm)
        return -flux * rdot[-1] - momentum * _lie.rotate(quat[-1], jnp.asarray(E1))

    def force(self, q, v, prm):
        if self.closed:
            return jnp.zeros_like(v)
        f = jnp.zeros((self.moving, 6)).at[-1, 3:].set(self.outlet_force(q, v, prm))
        out = jnp.concatenate([f.reshape(-1), jnp.zeros(self.n_labels)])
        if self.outlet_law == "prescribed":
            return out
        # the outflow's pressure less the Lagrangian's, on the outlet label (labelled) or
        # on the tube's volume (reduced), as in tube2d
        _, _, rho_u2 = self._coefficients(prm)
        extra = self.outflow(q, v, prm)[2] - 0.5 * rho_u2
        if self.labels:
            return out.at[-1].add(extra)
        return out + extra * self.q_gradient(
            lambda qq: self.h(prm) * jnp.sum(self.volumes(*self.nodes_of(qq), prm)), q)

    # --- momentum maps ----------------------------------------------------------
    def momentum_maps(self, q, p, prm):
        quat, r = self.nodes_of(q)
        m, lab_p = self._split(p, 6)
        out = {"linear": jnp.sum(m[:, 3:], axis=0),
               "angular": jnp.sum(jnp.cross(r, m[:, 3:]) + _lie.rotate(quat, m[:, :3]), axis=0)}
        if self.ends == "ring":
            out["fluid"] = jnp.sum(lab_p)
        return out

    def momentum_scale(self, q, p, prm):
        quat, r = self.nodes_of(q)
        m, lab_p = self._split(p, 6)
        out = {"linear": jnp.sum(jnp.linalg.norm(m[:, 3:], axis=1)),
               "angular": jnp.sum(jnp.linalg.norm(jnp.cross(r, m[:, 3:]), axis=1)
                                  + jnp.linalg.norm(m[:, :3], axis=1))}
        if self.ends == "ring":
            out["fluid"] = jnp.sum(jnp.abs(lab_p))
        return out

    # --- states -------------------------------------------------------------------
    def state(self, quat, r, omega, rdot, prm, label_rate: float = 0.0):
        """``(q, v)`` from all nodes (clamped node dropped); labels from the constraint.

        ``label_rate``: the ring's uniform label rate ``-Phi`` (its circulating flux).
        """
        quat, r, omega, rdot = (np.asarray(a, np.float64) for a in (quat, r, omega, rdot))
        rod = np.concatenate([quat, r], axis=1)[self.first:].reshape(-1)
        q = np.concatenate([rod, np.zeros(self.n_labels)])
        # compiled once per model shape: run op by op, each primitive compiles on its own
        from vibench._compiled import jitted

        v = np.array(jitted(self, "rates_to_tangent")(omega, rdot))
        if not self.labels:
            return q, v
        prm = {k: jnp.asarray(x, jnp.float64) for k, x in prm.items()}
        h = float(self.h(prm))
        f, fdot = (np.asarray(a) for a in jitted(self, "_volume_rates")(q, v, prm))
        if self.ends == "ring":  # psi_0 = 0, psi_k = h sum_{i<k} F_i
            lab = h * np.concatenate([[0.0], np.cumsum(f)[:-1]])
            lab_rate = label_rate + h * np.concatenate([[0.0], np.cumsum(fdot)[:-1]])
        else:
            lab, lab_rate = h * np.cumsum(f), h * np.cumsum(fdot)
        q[7 * self.moving:] = lab
        v[6 * self.moving:] = lab_rate
        return q, v

    def _volume_rates(self, q, v, prm):
        """Each segment's volume per length ``F_i`` and its rate along ``v``."""
        return self.q_jvp(lambda qq: self.volumes(*self.nodes_of(qq), prm), q, v)

    def straight(self):
        """The straight, unstretched cantilever along E1 at rest: (quat, r)."""
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (self.nodes, 1))
        r = np.zeros((self.nodes, 3))
        r[:, 0] = np.linspace(0.0, 1.0, self.nodes)
        return quat, r

    def reduced(self) -> SpatialTube:
        return SpatialTube(self.nodes, self.ends, self.fluid, labels=False,
                           outlet_law=self.outlet_law)

    def transverse_index(self) -> np.ndarray:
        """Positions in the tangent vector of the moving nodes' y velocities/displacements."""
        return 6 * np.arange(self.moving) + 4
