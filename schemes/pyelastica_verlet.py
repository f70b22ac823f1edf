"""Peer code: the free rod integrated by PyElastica's ``PositionVerlet``.

PyElastica (Gazzola, Dudte, McCormick & Mahadevan 2018, R. Soc. open sci. 5:
171628; version 1.0.0 measured here) is an independent 3-D Cosserat-rod code
(NumPy + numba).  Its spatial discretization is not ``vibench.models.rod2d``:
positions on nodes, rotations (directors) and spins on elements, curvature on
the interior Voronoi points between elements, and an incompressible
cross-section, so that an element of dilatation ``e`` has rotary inertia
``J / e``, its shear-stretch force is ``Q^T S sigma / e`` and its bending
couple ``B kappa / e_v^3`` (``e_v``: Voronoi dilatation).  The plug-in is
active only when ``pyelastica`` (import name ``elastica``) is installed
(``pip install .[peer]``).

How the comparison is made fair
-------------------------------
* the same rod: ``nodes - 1`` elements of rest length ``h = L / (nodes - 1)``,
  straight and unstretched at rest (rest ``kappa = 0``, rest ``sigma = 0``),
  mass ``rhoA h`` per element lumped half to each node (the model's
  half-weight end nodes), rotary inertia ``rhoI h`` about the out-of-plane
  director ``d1 = E3``, bending stiffness ``EI`` about ``d1``, axial stiffness
  ``EA`` along the tangent ``d3`` and in-plane shear stiffness ``GA`` along
  ``d2 = d3 x d1``.  Out-of-plane properties, which the planar motion never
  excites (it stays exactly planar): bending ``EI`` about ``d2``, twist ``EI``,
  shear ``GA`` along ``d1``, rotary inertia ``rhoI h`` about ``d2`` and
  ``2 rhoI h`` about ``d3``;
* the same initial state: node positions and velocities as given; element
  ``k`` has the angle ``(theta_k + theta_k+1) / 2`` (the model's strains use
  ``R(theta_k+1/2)``) and the spin ``(theta_dot_k + theta_dot_k+1) / 2``;
* the same ``dt`` and number of steps; no damping, gravity, constraints or
  callbacks; PyElastica's own loop (``PositionVerlet.step`` on a
  ``BaseSystemCollection``, what ``elastica.integrate`` runs);
* each code's own invariants: the energy is PyElastica's
  ``compute_translational_energy + compute_rotational_energy +
  compute_bending_energy + compute_shear_energy`` (each with its factor 1/2;
  of the variants tried, with or without ``1/e`` in the inertia and
  ``1/e_v^3`` in the bending energy, this sum is the best conserved); the
  momenta are PyElastica's node momenta ``m v`` and element spins
  ``Q^T J omega / e`` (the spin its equations advance; with ``J omega`` the
  angular momentum is not conserved at all, 9e-3 at any dt).  ``Trajectory.q,
  p`` are the state mapped back to the model's coordinates (node angle: mean
  of the adjacent element angles, the end element's at the ends; ``p`` the
  model's ``M v``), for plots and trajectory errors only.

Measured (free-rod-2d defaults)
-------------------------------
* same initial state, nodes = 32: the model's energy 5.177203, PyElastica's
  5.031124 (2.82 % lower).  Of the difference 0.146079, 0.145161 is exactly
  ``EI curvature^2 h / 2``, the bending energy of the two end half-elements,
  which carry no Voronoi point (first order in ``h``: the relative gap times
  ``nodes - 1`` is 0.870 to 0.913 from 8 to 256 nodes); 8.86e-4 is the
  rotary kinetic energy times ``1 - 1/e`` (``e = 1.03``: the ``J / e``
  inertia, independent of ``h``); the rest, 3.2e-5, is the lumping of the
  rotary inertia, second order in ``h``;
* energy: PyElastica's rod is not a Hamiltonian system once it stretches (the
  ``1/e`` and ``1/e_v^3`` factors above come without the matching forces),
  so its energy error is the semi-discrete model's, not the stepper's: 3.4 %
  over 2000 steps of 1e-4 and 3.6 % at dt = 2.5e-5; about 10 % by t = 2; the
  energy then grows and the run explodes near t = 6.5 at every dt tried
  (1e-4, 5e-5, 2.5e-5), near t = 2 at 128 nodes; on the soft convergence
  setup (5 nodes, EA = GA = 10) the energy grows from 3.9 to over 1e3 by
  t = 2.  Removing the ``1/e_v^3`` from the couple lowers the 3.4 % to 1.3 %;
  a stiffer rod (EA = GA = 1e4, no initial stretch) has 0.27 %;
* temporal order 1: position Verlet is second order for forces that depend on
  positions only, but PyElastica's internal torque contains ``J omega
  de/dt / e^2`` (and ``J omega x omega``, zero in the plane), evaluated with
  the velocities at the start of the step (PyElastica issue #420).  The
  trajectory error (nodes = 32, t = 0.2, against dt / 4 of the finest) falls
  by 2.0 to 2.3 per halving of dt from 4e-4 to 6.25e-6; with that term
  removed, by 4.0 to 4.4 below dt = 2e-4.  For the same reason the step is not a symplectic
  map, and there is no Hamiltonian to preserve;
* linear momentum: exact to round-off (node forces are differences of element
  stresses): 2.8e-15 after 2000 steps;
* angular momentum: not exact (the dilatation terms); first order in dt:
  5.6e-4 after 2000 steps of 1e-4, 2.8e-4 at 5e-5;
* stability: at 32 nodes stable to dt = 9e-4 (9.5e-4 diverges by t = 2), at
  128 nodes to 2e-4 (2.2e-4 diverges), the explicit axial limit ``2 / omega``;
* cost (2-core shared CPU): a step costs 20 to 35 us at 32 nodes and 35 to
  48 us at 128, best of 3 over 20000 steps (mostly Python and numba dispatch
  per kernel, nearly independent of the size: about 1 us per node-step at 32
  nodes, 0.3 us at 128); numba compiles PyElastica's kernels once (19 to 21
  s) and caches them on disk; a new process then loads them in under 1 s
  (``compile_time_s``).
"""

from __future__ import annotations

import functools
import math
import time
from typing import ClassVar, final

import numpy as np

from vibench._interfaces import AbstractCase, AbstractScheme, Trajectory

#: the one case whose state this plug-in maps
CASE = "free-rod-2d"
#: positions, velocities or spins past this many times their initial size count as diverged
BLOWUP = 1e6
#: steps between two divergence checks inside a long stretch between frames
CHECK_EVERY = 256

#: numba compiles (or loads from its disk cache) once per process
_WARMED = False


@functools.cache
def available() -> bool:
    """True when PyElastica imports."""
    try:
        import elastica  # noqa: F401
    except Exception:
        return False
    return True


def _midpoints(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a[1:] + a[:-1])


def _to_nodes(per_element: np.ndarray) -> np.ndarray:
    """Element values to nodes: mean of the two neighbours, the end element's at the ends."""
    return np.concatenate([per_element[:1], _midpoints(per_element), per_element[-1:]])


def _directors(phi: np.ndarray) -> np.ndarray:
    """PyElastica directors (rows d1, d2, d3; lab to local) of planar elements at ``phi``."""
    c, s = np.cos(phi), np.sin(phi)
    q = np.zeros((3, 3, phi.size))
    q[0, 2] = 1.0  # d1 = E3, out of plane
    q[1, 0], q[1, 1] = s, -c  # d2 = d3 x d1
    q[2, 0], q[2, 1] = c, s  # d3 = tangent
    return q


class _Rod:
    """A PyElastica system of one rod with the case's properties and initial state."""

    def __init__(self, case: AbstractCase):
        import elastica as ea

        prm = case.model_params()
        n = case.nodes - 1
        length = float(prm["length"])
        h = length / n
        ei, ea_, ga = float(prm["EI"]), float(prm["EA"]), float(prm["GA"])
        rho_a, rho_i = float(prm["rhoA"]), float(prm["rhoI"])
        # rest state straight along E1 (rest lengths h); every property that
        # enters the dynamics is overwritten below
        rod = ea.CosseratRod.straight_rod(
            n, start=np.zeros(3), direction=np.array([1.0, 0.0, 0.0]),
            normal=np.array([0.0, 0.0, 1.0]), base_length=length, base_radius=0.01 * length,
            density=1.0, youngs_modulus=1.0, shear_modulus=1.0,
        )
        if not (np.allclose(rod.rest_lengths, h) and not rod.rest_kappa.any()
                and not rod.rest_sigma.any()):
            raise RuntimeError("PyElastica's straight rod is not at rest as expected")
        rod.mass[:] = 0.0
        rod.mass[:-1] += 0.5 * rho_a * h
        rod.mass[1:] += 0.5 * rho_a * h
        for m in (rod.mass_second_moment_of_inertia, rod.inv_mass_second_moment_of_inertia,
                  rod.shear_matrix, rod.bend_matrix):
            m[:] = 0.0
        inertia = rho_i * h * np.array([1.0, 1.0, 2.0])
        for i in range(3):
            rod.mass_second_moment_of_inertia[i, i] = inertia[i]
            rod.inv_mass_second_moment_of_inertia[i, i] = 1.0 / inertia[i]
            rod.shear_matrix[i, i] = (ga, ga, ea_)[i]
            rod.bend_matrix[i, i] = ei

        q0, v0 = case.initial_state()
        g, w = q0.reshape(-1, 3), v0.reshape(-1, 3)
        self.phi0 = _midpoints(g[:, 0])
        rod.position_collection[:] = 0.0
        rod.position_collection[:2] = g[:, 1:].T
        rod.velocity_collection[:] = 0.0
        rod.velocity_collection[:2] = w[:, 1:].T
        rod.director_collection[:] = _directors(self.phi0)
        rod.omega_collection[:] = 0.0
        rod.omega_collection[0] = _midpoints(w[:, 0])  # local frame: about d1 = E3

        class Simulator(ea.BaseSystemCollection):
            pass

        sim = Simulator()
        sim.append(rod)
        sim.finalize()  # the rod's arrays become views into the block memory
        self.rod, self.sim, self.stepper = rod, sim, ea.PositionVerlet()
        self.mid = n // 2
        self.bounds = [BLOWUP * max(1.0, float(np.abs(a).max())) for a in (
            rod.position_collection, rod.velocity_collection, rod.omega_collection)]

    def snapshot(self):
        r = self.rod
        return (r.position_collection.copy(), r.velocity_collection.copy(),
                r.director_collection.copy(), r.omega_collection.copy())

    def _diverged(self) -> bool:
        """Not finite, or positions, velocities or spins past BLOWUP x their initial size."""
        r = self.rod
        arrays = (r.position_collection, r.velocity_collection, r.omega_collection)
        # a NaN fails the comparison, so it counts as diverged
        return not all(np.abs(a).max() <= b for a, b in zip(arrays, self.bounds, strict=True))

    def run(self, dt: float, steps: int, frames: int):
        """Step ``steps`` times, saving ``frames`` states at evenly spaced steps.

        Returns (states, step of each, turn of the middle element at each, the
        step by which the state diverged or None).
        """
        stepper, sim = self.stepper, self.sim
        omega_mid = self.rod.omega_collection[0, self.mid:self.mid + 1]
        t, dt = np.float64(0.0), np.float64(dt)
        # the middle element's accumulated rotation picks the branch of its angle
        turned = 0.0
        snaps, ks, turns = [self.snapshot()], [0], [0.0]
        k = 0
        with np.errstate(all="ignore"):
            for f in range(1, frames):
                target = (f * steps) // (frames - 1)
                while k < target:
                    w0 = omega_mid[0]
                    t = stepper.step(sim, t, dt)
                    turned += 0.5 * dt * (w0 + omega_mid[0])
                    k += 1
                    if k % CHECK_EVERY == 0 and self._diverged():
                        return snaps, ks, turns, k
                if self._diverged():
                    return snaps, ks, turns, k
                snaps.append(self.snapshot())
                ks.append(k)
                turns.append(turned)
        return snaps, ks, turns, None

    def invariants(self, snap) -> dict:
        """PyElastica's own energy and momenta of a saved state."""
        r = self.rod
        r.position_collection[:], r.velocity_collection[:] = snap[0], snap[1]
        r.director_collection[:], r.omega_collection[:] = snap[2], snap[3]
        r.compute_internal_forces_and_torques(np.float64(0.0))  # strains, dilatations
        energy = (r.compute_translational_energy() + r.compute_rotational_energy()
                  + r.compute_bending_energy() + r.compute_shear_energy())
        pos, vel, q, om = snap
        mv = r.mass * vel
        spin = np.einsum("ijk,jk->ik", r.mass_second_moment_of_inertia, om) / r.dilatation
        spin = np.einsum("jik,jk->ik", q, spin)  # Q^T (J omega / e): lab frame
        orbital = pos[0] * mv[1] - pos[1] * mv[0]
        return {
            "energy": float(energy),
            "linear": mv[:2].sum(axis=1),
            "angular": float(orbital.sum() + spin[2].sum()),
            "scale_linear": float(np.linalg.norm(mv[:2], axis=0).sum()),
            "scale_angular": float(np.abs(orbital).sum() + np.abs(spin[2]).sum()),
        }

    def to_model(self, snap, turn: float) -> tuple[np.ndarray, np.ndarray]:
        """The model's (q, v) of a saved state."""
        pos, vel, q, om = snap
        phi = np.unwrap(np.arctan2(q[2, 1], q[2, 0]))
        guess = self.phi0[self.mid] + turn
        phi += 2.0 * np.pi * np.round((guess - phi[self.mid]) / (2.0 * np.pi))
        g = np.column_stack([_to_nodes(phi), pos[0], pos[1]]).reshape(-1)
        v = np.column_stack([_to_nodes(om[0] * q[0, 2]), vel[0], vel[1]]).reshape(-1)
        return g, v


def _warm_up(case: AbstractCase) -> float:
    """Seconds to compile (or load from numba's disk cache) PyElastica's kernels, once."""
    global _WARMED
    if _WARMED:
        return 0.0
    t0 = time.perf_counter()
    rod = _Rod(case)
    snaps, _, _, _ = rod.run(1e-9, 4, 3)
    rod.invariants(snaps[-1])
    _WARMED = True
    return time.perf_counter() - t0


@final
class PyElasticaVerlet(AbstractScheme):
    name: ClassVar[str] = "pyelastica-verlet"
    family: ClassVar[str] = "peer"
    description: ClassVar[str] = (
        "peer code: PyElastica's own Cosserat rod stepped by its position Verlet (optional)"
    )
    #: measured: first order on this rod (velocity-dependent torque at the old velocity)
    temporal_order: ClassVar[int] = 1
    symplectic: ClassVar[bool] = False
    conserves: ClassVar[frozenset[str]] = frozenset({"linear_momentum"})
    model_kinds: ClassVar[frozenset[str]] = frozenset({"lagrangian"})
    peer: ClassVar[bool] = True

    def supports(self, case: AbstractCase) -> bool:
        return case.name == CASE and case.model.kind in self.model_kinds and available()

    def unavailable(self) -> str | None:
        return None if available() else (
            "PyElastica is not installed; install the peer extra: pip install "
            "'vibench[peer]' (or pip install pyelastica)")

    def solve(self, case, dt, steps, frames=201, rtol=None, atol=None, repeats=1,
              max_steps=None):
        import jax.numpy as jnp

        steps, frames = int(steps), max(2, int(frames))
        compile_s = _warm_up(case)
        best, out, rod = math.inf, None, None
        for _ in range(max(1, repeats)):
            rod = _Rod(case)
            t0 = time.perf_counter()
            out = rod.run(dt, steps, frames)
            best = min(best, time.perf_counter() - t0)
        snaps, ks, turns, bad = out
        prm = {k: jnp.asarray(v, jnp.float64) for k, v in case.model_params().items()}
        mass = np.asarray(case.model.mass_diagonal(prm))
        qv = [rod.to_model(s, tr) for s, tr in zip(snaps, turns, strict=True)]
        q = np.array([g for g, _ in qv])
        p = np.array([mass * v for _, v in qv])
        common = dict(wall_time_s=best, compile_time_s=compile_s, repeats=repeats)
        if bad is not None:
            nan = np.full((1, q.shape[1]), np.nan)
            return Trajectory(
                t=np.array(ks + [bad], dtype=float) * dt, q=np.concatenate([q, nan]),
                p=np.concatenate([p, nan]), status="unstable",
                reason=f"state not finite or past {BLOWUP:g} x its initial size by step {bad}",
                failed_step=bad, stats={"newton_iterations": None, "num_steps": bad,
                                        "rhs_evals": bad}, **common,
            )
        inv = [rod.invariants(s) for s in snaps]
        invariants = {
            "energy": np.array([i["energy"] for i in inv]),
            "maps": {"linear": np.array([i["linear"] for i in inv]),
                     "angular": np.array([i["angular"] for i in inv])},
            "scale": {"linear": np.array([i["scale_linear"] for i in inv]),
                      "angular": np.array([i["scale_angular"] for i in inv])},
        }
        return Trajectory(
            t=np.asarray(ks, dtype=float) * dt, q=q, p=p,
            stats={"newton_iterations": None, "num_steps": steps, "rhs_evals": steps},
            invariants=invariants, **common,
        )
