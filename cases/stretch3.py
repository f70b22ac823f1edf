"""stretch3: the seed's three-node stretching tube with fluid inflow.

Equilibria ``x*(u0)`` over a range of inflow speeds and their linear
stability (seed, "Steady states and their stability as a function of u0").
The model and the closure of the slide's parameters are documented in
:mod:`vibench.models.stretch3`; the seed's ``T = 1`` is the default horizon
(``dt * steps = 1e-4 * 1e4``) and ``mu0`` drops out once labels are eliminated.

References (self-consistency, docs/physics.md, sec. 7):

- started at an equilibrium (``perturb = 0``), every scheme must stay on it:
  column ``case_equilibrium_deviation = max_t |x(t) - x*|``;
- started at ``x* + perturb``, the growth or decay rate measured from the
  run (Prony fit of a two-term exponential to ``x(t) - x*``) must match the
  leading eigenvalue of the 2x2 linearization: ``case_growth_rate_measured``
  against ``case_growth_rate_theory``.
"""

from __future__ import annotations

import functools
from typing import ClassVar, final

import numpy as np

from vibench._interfaces import AbstractCase, BadInput, Parameter, Trajectory
from vibench._metrics import prony_rates
from vibench.models import StretchingTube3


@final
class Stretch3(AbstractCase):
    name: ClassVar[str] = "stretch3"
    description: ClassVar[str] = (
        "seed's 3-node stretching tube with inflow: equilibria x*(u0) and their stability"
    )
    parameters: ClassVar[dict[str, Parameter]] = {
        "h": Parameter(0.1, "reference segment length", low=0.0, low_inclusive=False),
        "rho": Parameter(11.0, "fluid density", low=0.0),
        "F1": Parameter(2.0, "cross-section A (rest volume per length)", low=0.0,
                        low_inclusive=False),
        "alpha": Parameter(1.0, "tube mass per reference length", low=0.0, low_inclusive=False),
        "beta": Parameter(3.0, "stretching stiffness", low=0.0, low_inclusive=False),
        "xi": Parameter(1.0, "weight of Benjamin's open-end force (0 or 1)", low=0.0, high=1.0),
        "u0": Parameter(0.1, "inflow speed at the inlet (reference units)", low=0.0),
        "branch": Parameter(0, "equilibrium branch: 0 upper (x* near 0), 1 lower", low=0,
                            high=1, integer=True),
        "perturb": Parameter(0.0, "initial offset x(0) - x*", low=-0.1, high=0.1),
    }
    default_nodes: ClassVar[int] = 3
    fixed_nodes: ClassVar[int] = 3
    default_dt: ClassVar[float] = 1e-4
    default_steps: ClassVar[int] = 10_000
    diagnostics: ClassVar[frozenset[str]] = frozenset()

    def make_model(self):
        return StretchingTube3()

    def model_params(self):
        return {k: v for k, v in self.params.items() if k not in ("branch", "perturb")}

    @functools.cached_property
    def _x_star(self) -> float:
        from vibench._stability import equilibrium

        roots = self.model.equilibria(self.model_params())
        if not roots:
            raise BadInput(f"stretch3 has no equilibrium at u0={self.params['u0']:g} "
                           "(past the saddle-node); lower u0 or xi")
        x, ok = equilibrium(self.model, [roots[int(self.params["branch"])]], self.model_params())
        if not ok or x[0] <= -1.0:
            raise BadInput("stretch3: equilibrium not found (Gamma must stay > 0)")
        return float(x[0])

    def x_star(self) -> float:
        """The equilibrium of the discrete model on the chosen branch."""
        return self._x_star

    def initial_state(self):
        return np.array([self.x_star() + self.params["perturb"]]), np.zeros(1)

    @functools.cached_property
    def _theory(self) -> complex:
        from vibench._stability import leading_eigenvalue, linearization

        return leading_eigenvalue(linearization(self.model, [self.x_star()], self.model_params()))

    def theory(self) -> complex:
        """Leading eigenvalue of the 2x2 linearization at the equilibrium."""
        return self._theory

    def evaluate(self, traj: Trajectory):
        xs = self.x_star()
        lam = self.theory()
        out = {"case_u0": self.params["u0"], "case_branch": int(self.params["branch"]),
               "case_x_star": xs, "case_growth_rate_theory": lam.real,
               "case_frequency_theory": abs(lam.imag), "case_equilibrium_deviation": None,
               "case_growth_rate_measured": None, "case_growth_rate_rel_error": None}
        if traj.status != "ok":
            return out
        dev = traj.q[:, 0] - xs
        if self.params["perturb"] == 0.0:
            out["case_equilibrium_deviation"] = float(np.max(np.abs(dev)))
        else:
            # the rate of the dominant mode: a two-term fit, because the response
            # of the 1-dof model is a sum of two exponentials (or a damped pair)
            measured = float(prony_rates(traj.t, dev, order=2)[0].real)
            out["case_growth_rate_measured"] = measured
            out["case_growth_rate_rel_error"] = abs(measured - lam.real) / abs(lam.real)
        return out
