"""Planar fluid-conveying tube: the garden hose restricted to SE(2).

The Gay-Balmaz-Putkaradze Lagrangian (docs/physics.md, sec. 1) on the planar rod of
``rod2d`` (same nodes, strains and lumped masses), in the dimensionless scaling
of docs/physics.md, sec. 8: ``L = 1``, ``EI = 1``, tube plus fluid mass per length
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

(``Gamma_i = (r_i+1 - r_i)/h``: ``|r_dot + u r'|^2`` of docs/physics.md, sec. 1).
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
the linearization is Paidoussis' equation (the tests check it against docs/physics.md,
sec. 8).

Open outlet.  Benjamin's force on the outlet node, ``-rho Phi_L (r_dot_L +
w_L d1(theta_L))``, enters by Lagrange-d'Alembert (Marsden & West 2001,
sec. 3); ``d1`` is the node's director (the tangent, to within the shear
strain), a nodal quantity, so the follower part keeps the spatial order.  With
it, the pressure of an ambient static pressure at the outlet, ``rho w_L^2 /
2`` (Bernoulli), replaces the action's ``rho U^2 / 2``: its difference does
virtual work on the tube's volume (as a force on the outlet label, which the
constraints make the volume).  ``outlet_law`` says what ``Phi_L`` and the
exit speed ``w_L = Phi_L / A_L`` are:

- ``outflow`` (the default): the model's own, ``Phi_L = U - phi_dot_L`` through
  the outlet segment's section ``A_L``: the momentum that leaves is the
  fluid's (``stretch3``'s law; that case keeps the seed's Lagrangian, without
  the ambient-pressure term, whose equilibria it reproduces);
- ``prescribed``: the inflow's ``U`` through ``A0``, ``rho Phi_L = sqrt(beta) u``,
  ``rho Phi_L w_L = u^2``.

The two coincide on an inextensible tube of constant section (``phi_dot_L =
0``), so the classical boundaries are the same under both (the tests check
it).  On an extensible tube they differ at first order in the outlet's axial
motion: as the tube stretches, the fluid filling it lowers the outflow, and the
thrust falls by ``2 rho U phi_dot_L``; the velocity term ``-rho U r_dot_L`` and
the outlet pressure's fall ``rho U phi_dot_L`` cancel it, so under
``outflow`` the axial modes exchange no energy with the flow to first order
(the cantilever's linearization: largest real part 9e-11, round-off, at 65
nodes and u = 5), while ``prescribed`` leaves the thrust term out and damps
them (largest real part -8e-5 there).  On ``collapsible-tube`` the outflow's
momentum flux runs between 0.78 and 1.25 times the prescribed one over the
default run, and the tip moves up to 0.016 L apart by t = 1: ``outflow`` is
the default because it is the model's own momentum balance and adds no
damping the model does not have; ``prescribed`` is kept for comparison.
(Thrust from the model's flux without the matching pressure makes every axial
mode grow, at about ``0.56 u`` at 64 nodes: the pressure term is what keeps
the law consistent.)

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
#: what an open outlet's force and pressure are evaluated with (module docstring)
OUTLET_LAWS = ("prescribed", "outflow")
_FIXED = {"clamped": (0, 1, 2), "pinned": (1, 2), "free": ()}


def _outflow(rho, rho_u, rho_u2, rate, area):
    """``(rho Phi, rho Phi^2 / A, rho Phi^2 / (2 A^2))`` of the outflow ``Phi = U - rate``
    through an outlet section ``A``, from the coefficients (finite at ``beta = 0``)."""
    flux2 = rho_u2 - 2.0 * rho_u * rate + rho * rate**2
    return rho_u - rho * rate, flux2 / area, 0.5 * flux2 / area**2


def flow_coefficients(prm):
    """``(rho, rho U, rho U^2) = (beta, sqrt(beta) u, u^2)``: finite at ``beta = 0``."""
    beta, u = prm["beta"], prm["u"]
    return beta, jnp.sqrt(beta) * u, u**2


class PlanarTube(AbstractModel):
    kind: ClassVar[str] = "lagrangian"
    free: ClassVar[bool] = False

    def __init__(self, nodes: int, inlet: str = "clamped", outlet: str = "free",
                 labels: bool = True, outlet_law: str = "outflow"):
        if inlet not in INLETS or outlet not in OUTLETS:
            raise ValueError(f"inlet in {INLETS}, outlet in {OUTLETS}; got {inlet}, {outlet}")
        if outlet_law not in OUTLET_LAWS:
            raise ValueError(f"outlet_law in {OUTLET_LAWS}; got {outlet_law!r}")
        self.nodes, self.inlet, self.outlet, self.labels = int(nodes), inlet, outlet, labels
        self.outlet_law = outlet_law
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
        return (type(self).__name__, self.nodes, self.inlet, self.outlet, self.labels,
                self.outlet_law)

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
        return self._embed(q[: self.n_rod], self.straight().reshape(-1))

    def rod_rate(self, v):
        return self._embed(v[: self.n_rod], np.zeros(3 * self.nodes))

    def _embed(self, free, fixed):
        """The (N, 3) nodes with ``free`` at ``free_index`` and ``fixed`` elsewhere, as a
        concatenation of contiguous runs (the supports fix a few coordinates at the
        ends): a scatter and its derivatives were 15% of a planar tube's compiled step."""
        pieces, at, taken = [], 0, 0
        for start, stop in _runs(self.free_index):
            if start > at:
                pieces.append(jnp.asarray(fixed[at:start]))
            pieces.append(free[taken: taken + stop - start])
            taken += stop - start
            at = stop
        if at < 3 * self.nodes:
            pieces.append(jnp.asarray(fixed[at:]))
        return jnp.concatenate(pieces).reshape(self.nodes, 3)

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
        h, w = self.h, jnp.asarray(np.r_[0.5, np.ones(self.nodes - 2), 0.5])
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

    def outflow(self, q, v, prm):
        """``(rho Phi_L, rho Phi_L w_L, p_L)`` at the outlet: the mass flux, the momentum
        flux (``w_L = Phi_L / A_L`` the exit speed relative to the tube) and the
        pressure ``rho w_L^2 / 2`` that an ambient static pressure puts there, by the
        case's outlet law: the prescribed flow's (``Phi_L = U``, ``A_L = A0``) or the
        model's own outflow."""
        rho, rho_u, rho_u2 = self._coefficients(prm)
        if self.outlet_law == "prescribed":
            return rho_u, rho_u2, 0.5 * rho_u2
        g, gdot = self.rod(q), self.rod_rate(v)
        big_q, _, rate = self._label_state(q, v, g, gdot, prm)
        stretch = jnp.linalg.norm(g[-1, 1:] - g[-2, 1:]) / self.h
        return _outflow(rho, rho_u, rho_u2, rate, big_q[-1] / stretch)

    def outlet_force(self, q, v, prm):
        """Benjamin's force on the outlet node, (fx, fy)."""
        g, gdot = self.rod(q), self.rod_rate(v)
        flux, momentum, _ = self.outflow(q, v, prm)
        d1 = jnp.stack([jnp.cos(g[-1, 0]), jnp.sin(g[-1, 0])])
        return -flux * gdot[-1, 1:] - momentum * d1

    def force(self, q, v, prm):
        if self.outlet != "free":
            return jnp.zeros_like(q)
        # the free outlet node's (theta, x, y) are the last free coordinates
        rod = jnp.concatenate([jnp.zeros(self.n_rod - 2), self.outlet_force(q, v, prm)])
        out = jnp.concatenate([rod, jnp.zeros(q.size - self.n_rod)])
        if self.outlet_law == "prescribed":  # its pressure is the Lagrangian's term
            return out
        # the outflow's pressure less the Lagrangian's rho U^2 / 2: its virtual work on
        # the tube's volume V, which the constraints make the outlet label's (sum_i h Q_i
        # = phi_L): on the label, a force local to the outlet's block (on V(q) it would
        # couple every node to the outlet and break the Newton matrix's band); the two
        # differ by a sum of constraint gradients, which the multipliers take up
        _, _, rho_u2 = self._coefficients(prm)
        extra = self.outflow(q, v, prm)[2] - 0.5 * rho_u2
        if self.labels:
            return out.at[-1].add(extra)
        return out + extra * self.q_gradient(
            lambda qq: self.h * jnp.sum(self.volumes(self.rod(qq), prm)), q)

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
        return PlanarTube(self.nodes, self.inlet, self.outlet, labels=False,
                          outlet_law=self.outlet_law)

    def rotation_coordinates(self) -> np.ndarray:
        """The free nodes' angles (``theta`` of ``(theta, x, y)``); labels are not."""
        out = np.zeros(self.n_dof, dtype=bool)
        out[: self.n_rod] = self.free_index % 3 == 0
        return out

    def transverse_index(self) -> np.ndarray:
        """Positions in q of the nodes' y coordinates (the transverse deflection)."""
        return np.nonzero(self.free_index % 3 == 2)[0]


def _runs(index: np.ndarray) -> list[tuple[int, int]]:
    """Maximal ranges ``[start, stop)`` of consecutive entries of a sorted index array."""
    out: list[tuple[int, int]] = []
    for i in index.tolist():
        if out and out[-1][1] == i:
            out[-1] = (out[-1][0], i + 1)
        else:
            out.append((i, i + 1))
    return out
