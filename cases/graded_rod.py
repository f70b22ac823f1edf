"""graded-rod: the free planar rod of free-rod-2d with a stiff region.

The segments whose midpoints lie in ``[start, start + extent]`` (fractions of
the length; at least one segment) have ``EI``, ``EA`` and ``GA`` all
``contrast`` times those of the rest, at the same density: their wave speeds,
and the highest frequencies of their elements, are ``sqrt(contrast)`` times
higher, so a uniform explicit step is set by a tenth of the rod
(docs/physics.md, sec. 3.5).  The motion, diagnostics and invariants are those
of free-rod-2d (the same arc, flight, spin and unbending; unstretched by
default, so that the stiff region starts at rest in its strains): a closed
system whose energy, linear momentum and angular momentum are invariants.
Its rotary inertia is ten times free-rod-2d's, so that the shear-rotation
frequency ``sqrt(GA / rhoI)`` stays below the axial ones: the stiff region's
limit is set by its wave speed.

At the defaults (32 nodes, ``EA = GA = 1e3``, ``contrast = 10`` over the last
tenth: three segments) the soft segments' explicit limit is about 1e-3 and the
stiff ones' about 3e-4.
"""

from __future__ import annotations

from typing import ClassVar, final

from vibench.cases.free_rod_2d import FreeRod2D

from vibench._interfaces import AbstractCase, BadInput, Parameter
from vibench.models.graded_rod import GradedRod, stiff_segments


@final
class GradedRodCase(AbstractCase):
    name: ClassVar[str] = "graded-rod"
    description: ClassVar[str] = (
        "free planar rod with a stiff region: the uniform explicit step is set by a tenth of it")
    parameters: ClassVar[dict[str, Parameter]] = {
        **FreeRod2D.parameters,
        "stretch": Parameter(0.0, "initial axial strain", low=-0.5, high=1.0),
        "rhoI": Parameter(0.1, "rotary inertia per length", low=0.0, low_inclusive=False),
        "contrast": Parameter(10.0, "stiffness of the stiff region over the rest's (EI, EA, GA)",
                              low=0.0, low_inclusive=False),
        "start": Parameter(0.9, "where the stiff region starts, as a fraction of the length",
                           low=0.0, high=1.0),
        "extent": Parameter(0.1, "length of the stiff region, as a fraction of the length",
                            low=0.0, high=1.0, low_inclusive=False),
    }
    default_nodes: ClassVar[int] = 32
    min_nodes: ClassVar[int] = 3
    default_dt: ClassVar[float] = 2.5e-4
    default_steps: ClassVar[int] = 10_000
    #: smooth and mildly stiff (as free-rod-2d's), the stiff segment 16 times stiffer: its
    #: elements step four times per step of the rest in an asynchronous scheme
    convergence: ClassVar[dict] = {"nodes": 6, "t_final": 2.0,
                                   "params": {"EA": 10.0, "GA": 10.0, "rhoI": 0.1,
                                              "contrast": 16.0}}
    #: the smoke runs (and the conservation checks, at the defaults) on three nodes: the
    #: second of the two segments stiff
    smoke: ClassVar[dict] = {"nodes": 3, "params": convergence["params"]}
    #: the schemes that also run free-rod-2d (the same model but for the stiff region) pass
    #: every check there in the default test session; here, spacetime-avi among them, with
    #: ``nox -s verify`` (tests/test_avi.py checks spacetime-avi in the default session)
    slow_checks: ClassVar[frozenset[str]] = frozenset({"row", "temporal_order", "conservation"})
    diagnostics: ClassVar[frozenset[str]] = frozenset({"energy", "momentum"})

    def make_model(self):
        p = self.params
        if p["start"] + p["extent"] > 1.0 + 1e-12:
            raise BadInput(f"start + extent must be at most 1 (the stiff region within the "
                           f"rod); got start={p['start']:g}, extent={p['extent']:g}")
        return GradedRod(self.nodes, stiff_segments(self.nodes, p["start"], p["extent"]))

    def model_params(self):
        keys = ("length", "EI", "EA", "GA", "rhoA", "rhoI", "contrast")
        return {k: self.params[k] for k in keys}

    #: the same initial arc as free-rod-2d (it reads only the parameters both cases have)
    initial_state = FreeRod2D.initial_state
