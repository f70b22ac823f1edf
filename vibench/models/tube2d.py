"""Planar fluid-conveying tube: the garden hose restricted to SE(2).

The Gay-Balmaz-Putkaradze Lagrangian (physics.md sec. 1) on the planar rod of
``rod2d`` (same nodes, strains and lumped masses), in the dimensionless scaling
of physics.md sec. 8: ``L = 1``, ``EI = 1``, tube plus fluid mass per length
``m + M = 1``, mass ratio ``beta = M``, flow speed ``u = U sqrt(M)``.

Fluid.  Labels ``psi_k`` sit at the nodes, in volume units (``Q0 = 1``); they
are stored relative to the inlet's prescribed label ``psi_0(t) = -U t``, as
``phi_k = psi_k - psi_0(t)`` with ``phi_0 = 0``, which makes the Lagrangian
autonomous.  The volume flux through node ``k`` is ``Phi_k = U - phi_dot_k``
(``U`` the inflow flux at the undeformed section ``A0 = 1``), the fluid volume
of segment ``i`` is ``h Q_i`` with ``Q_i = (phi_i+1 - phi_i) / h``, so the
discrete conservation law ``d/dt (h Q_i) = Phi_i - Phi_i+1`` holds exactly.
The holonomic volume constraint, one per segment, with its multiplier (the
pressure) carried by the schemes:

    Q_i = F_i := A(|Gamma_i|) |Gamma_i|,    A(s) = A0 s^(-2 nu)

``nu`` is the wall's Poisson ratio: a stretched tube narrows (``nu = 0``: a
constant section; ``nu = 1/2`` would keep ``Q`` fixed).  The fluid moves at the
segment's mean relative speed ``u_i = (Phi_i + Phi_i+1) / (2 Q_i)`` (reference
units), and its kinetic energy, lumped like the tube's, is

    T_f = sum_i h rho Q_i [ (|r_dot_i|^2 + |r_dot_i+1|^2)/4
                            + u_i Gamma_i . (r_dot_i + r_dot_i+1)/2 + u_i^2 |Gamma_i|^2 / 2 ]

(``Gamma_i = (r_i+1 - r_i)/h``: ``|r_dot + u r'|^2`` of physics.md sec. 1).
It is written with the coefficients ``rho = beta``, ``rho U = sqrt(beta) u``
and ``rho U^2 = u^2``, which stay finite at ``beta = 0`` (Beck's column: the
fluid becomes a follower load).

Outlet pressure.  Left free, the outlet label's natural boundary condition
puts the multiplier, not the static pressure, at zero there, i.e. a static
pressure of ``-rho U^2 / 2`` (Bernoulli suction) along the tube: the
transverse stiffness of a supported pipe would then see ``M U^2 / 2`` instead
of ``M U^2`` and diverge at ``pi sqrt 2`` instead of ``pi``.  An ambient
(zero) static pressure at the outlet is the boundary term ``+ rho U^2 / 2 *
V`` of the action, ``V = sum_i h F_i`` the tube's volume: it is in the
Lagrangian, so supported pipes stay conservative.  With it the straight,
unstretched tube with uniform flow is an equilibrium for every support, and
the linearization is Paidoussis' equation (the tests check it against sec. 8).

Open outlet.  Benjamin's force on the outlet node, ``-M U (r_dot_L + U
d1(theta_L))`` with the prescribed flow's ``M U`` and ``M U^2``, enters by
Lagrange-d'Alembert (Marsden & West 2001, sec. 3); ``d1`` is the node's
director (the tangent, to within the shear strain), a nodal quantity, so the
follower part keeps the spatial order.  Evaluating it instead at the outlet's
own flux ``Phi_L`` makes the thrust fall as the tube extends, which feeds
every axial mode (measured: growth rate about ``0.56 u`` at 64 nodes, far
below the lateral threshold): an effect of the extensible model outside the
classical theory, which we leave out.

Supports: the inlet is ``clamped`` (node 0 fixed: inflow from a fixed nozzle)
or ``pinned``; the outlet ``free`` (open, with Benjamin's force), ``pinned``
or ``clamped`` (no work by the outlet force: a closed, gyroscopic system).
Fixed coordinates are removed; the free ones are ``q``.

``labels=False`` gives the reduced model: the constraint solved for the labels
(``phi_k = h sum_i<k F_i``), the same dynamics in the tube's coordinates only.
The linear stability tool uses it; the schemes run the labelled one.
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from vibench._interfaces import AbstractModel

INLETS = ("clamped", "pinned")
OUTLETS = ("free", "pinned", "clamped")
_FIXED = {"clamped": (0, 1, 2), "pinned": (1, 2), "free": ()}


def flow_coefficients(prm):
    """``(rho, rho U, rho U^2) = (beta, sqrt(beta) u, u^2)``: finite at ``beta = 0``."""
    beta, u = prm["beta"], prm["u"]
    return beta, jnp.sqrt(beta) * u, u**2


class PlanarTube(AbstractModel):
    kind: ClassVar[str] = "lagrangian"
    free: ClassVar[bool] = False

    def __init__(self, nodes: int, inlet: str = "clamped", outlet: str = "free",
                 labels: bool = True):
        if inlet not in INLETS or outlet not in OUTLETS:
            raise ValueError(f"inlet in {INLETS}, outlet in {OUTLETS}; got {inlet}, {outlet}")
        self.nodes, self.inlet, self.outlet, self.labels = int(nodes), inlet, outlet, labels
        n = self.nodes
        fixed = [3 * 0 + c for c in _FIXED[inlet]] + [3 * (n - 1) + c for c in _FIXED[outlet]]
        self.fixed = np.array(sorted(fixed), dtype=int)
        self.free_index = np.setdiff1d(np.arange(3 * n), self.fixed)
        self.n_rod = self.free_index.size

    # the open outlet does work; supported ends make the system closed
    @property
    def closed(self) -> bool:  # type: ignore[override]
        return self.outlet != "free"

    @property
    def n_dof(self) -> int:
        return self.n_rod + (self.nodes - 1 if self.labels else 0)

    def static_key(self) -> tuple:
        return (type(self).__name__, self.nodes, self.inlet, self.outlet, self.labels)

    def blocks(self):
        """Node k: its free coordinates, its label (k >= 1), the multiplier of segment k - 1.

        The multiplier goes with the segment's far node, whose label enters the
        constraint with weight 1/h: every diagonal block is then a
        non-singular saddle-point block, which block elimination without
        pivoting between blocks needs.
        """
        if not self.labels:
            return None  # the eliminated labels are cumulative sums: dense coupling
        n, rows = self.nodes, []
        for k in range(n):
            row = list(np.nonzero(self.free_index // 3 == k)[0])
            if k >= 1:
                row += [self.n_rod + k - 1, self.n_dof + k - 1]
            rows.append(row)
        width = max(len(r) for r in rows)
        return np.array([r + [-1] * (width - len(r)) for r in rows])

    # --- configuration ------------------------------------------------------
    @property
    def h(self) -> float:
        return 1.0 / (self.nodes - 1)

    def straight(self) -> np.ndarray:
        """The straight, unstretched tube along E1 (all nodes, (theta, x, y))."""
        g = np.zeros((self.nodes, 3))
        g[:, 1] = np.linspace(0.0, 1.0, self.nodes)
        return g

    def rod(self, q):
        """All nodes (N, 3) from the free coordinates (fixed ones at the straight state)."""
        base = jnp.asarray(self.straight().reshape(-1))
        return base.at[self.free_index].set(q[: self.n_rod]).reshape(self.nodes, 3)

    def rod_rate(self, v):
        full = jnp.zeros(3 * self.nodes).at[self.free_index].set(v[: self.n_rod])
        return full.reshape(self.nodes, 3)

    def section(self, stretch, prm):
        """Area law A(|Gamma|) = A0 |Gamma|^(-2 nu), A0 = 1."""
        return stretch ** (-2.0 * prm["nu"])

    def volumes(self, g, prm):
        """F_i = A |Gamma_i|: fluid volume per reference length the tube's shape allows."""
        stretch = jnp.linalg.norm(g[1:, 1:] - g[:-1, 1:], axis=1) / self.h
        return self.section(stretch, prm) * stretch

    def strains(self, g):
        th, r = g[:, 0], g[:, 1:]
        mid = 0.5 * (th[1:] + th[:-1])
        d = r[1:] - r[:-1]
        c, s = jnp.cos(mid), jnp.sin(mid)
        return ((th[1:] - th[:-1]) / self.h, (c * d[:, 0] + s * d[:, 1]) / self.h,
                (-s * d[:, 0] + c * d[:, 1]) / self.h)

    def potential(self, g, prm):
        om, g1, g2 = self.strains(g)
        dens = om**2 + prm["EA"] * (g1 - 1.0) ** 2 + prm["GA"] * g2**2
        return 0.5 * self.h * jnp.sum(dens)

    # --- fluid --------------------------------------------------------------
    def _label_state(self, q, v, g, gdot, prm):
        """Segment volumes Q_i, mean label rates D_i and the outlet's label rate."""
        if self.labels:
            phi = jnp.concatenate([jnp.zeros(1), q[self.n_rod:]])
            rate = jnp.concatenate([jnp.zeros(1), v[self.n_rod:]])
            big_q = (phi[1:] - phi[:-1]) / self.h
        else:
            big_q, fdot = jax.jvp(lambda gg: self.volumes(gg, prm), (g,), (gdot,))
            rate = jnp.concatenate([jnp.zeros(1), self.h * jnp.cumsum(fdot)])
        return big_q, 0.5 * (rate[1:] + rate[:-1]), rate[-1]

    def _coefficients(self, prm):
        return flow_coefficients(prm)

    def lagrangian(self, q, v, prm):
        """The Lagrangian, traced once per model shape in a process (``jitted``), as the
        spatial tube's: every derivative a scheme or the linear theory takes starts from
        the same trace."""
        from vibench._compiled import jitted

        return jitted(self, "_lagrangian")(q, v, prm)

    def _lagrangian(self, q, v, prm):
        g, gdot = self.rod(q), self.rod_rate(v)
        h, w = self.h, jnp.ones(self.nodes).at[0].set(0.5).at[-1].set(0.5)
        rho, rho_u, rho_u2 = self._coefficients(prm)
        rdot2 = jnp.sum(gdot[:, 1:] ** 2, axis=1)
        tube = 0.5 * h * jnp.sum(w * ((1.0 - rho) * rdot2 + prm["rhoI"] * gdot[:, 0] ** 2))
        big_q, dbar, _ = self._label_state(q, v, g, gdot, prm)
        gam = (g[1:, 1:] - g[:-1, 1:]) / h
        vbar = 0.5 * (gdot[1:, 1:] + gdot[:-1, 1:])
        flux_rho = rho_u - rho * dbar  # rho Phi_i (mean of the segment's two nodes)
        flux2_rho = rho_u2 - 2.0 * rho_u * dbar + rho * dbar**2  # rho Phi_i^2
        fluid = h * jnp.sum(0.25 * rho * big_q * (rdot2[1:] + rdot2[:-1])
                            + flux_rho * jnp.sum(gam * vbar, axis=1)
                            + 0.5 * flux2_rho * jnp.sum(gam**2, axis=1) / big_q)
        outlet_pressure = 0.5 * rho_u2 * h * jnp.sum(self.volumes(g, prm))
        return tube + fluid + outlet_pressure - self.potential(g, prm)

    @property
    def constrained(self) -> bool:  # type: ignore[override]
        return self.labels

    def constraints(self, q, prm):
        if not self.labels:
            return None
        g = self.rod(q)
        phi = jnp.concatenate([jnp.zeros(1), q[self.n_rod:]])
        return (phi[1:] - phi[:-1]) / self.h - self.volumes(g, prm)

    def outlet_force(self, q, v, prm):
        """Benjamin's force on the outlet node, (fx, fy)."""
        g, gdot = self.rod(q), self.rod_rate(v)
        _, rho_u, rho_u2 = self._coefficients(prm)
        d1 = jnp.stack([jnp.cos(g[-1, 0]), jnp.sin(g[-1, 0])])
        return -rho_u * gdot[-1, 1:] - rho_u2 * d1

    def force(self, q, v, prm):
        if self.outlet != "free":
            return jnp.zeros_like(q)
        full = jnp.zeros((self.nodes, 3)).at[-1, 1:].set(self.outlet_force(q, v, prm))
        rod = full.reshape(-1)[self.free_index]
        return jnp.concatenate([rod, jnp.zeros(q.size - self.n_rod)])

    # --- states ---------------------------------------------------------------
    def state(self, g, gdot, prm):
        """Free coordinates and velocities from all nodes; labels from the constraint."""
        g, gdot = jnp.asarray(g, jnp.float64), jnp.asarray(gdot, jnp.float64)
        q = g.reshape(-1)[self.free_index]
        v = gdot.reshape(-1)[self.free_index]
        if self.labels:
            prm = {k: jnp.asarray(x, jnp.float64) for k, x in prm.items()}
            f, fdot = jax.jvp(lambda gg: self.volumes(gg, prm), (g,), (gdot,))
            q = jnp.concatenate([q, self.h * jnp.cumsum(f)])
            v = jnp.concatenate([v, self.h * jnp.cumsum(fdot)])
        return np.asarray(q), np.asarray(v)

    def reduced(self) -> PlanarTube:
        return PlanarTube(self.nodes, self.inlet, self.outlet, labels=False)

    def rotation_coordinates(self) -> np.ndarray:
        """The free nodes' angles (``theta`` of ``(theta, x, y)``); labels are not."""
        out = np.zeros(self.n_dof, dtype=bool)
        out[: self.n_rod] = self.free_index % 3 == 0
        return out

    def transverse_index(self) -> np.ndarray:
        """Positions in q of the nodes' y coordinates (the transverse deflection)."""
        return np.nonzero(self.free_index % 3 == 2)[0]
