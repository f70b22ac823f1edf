"""The planar rod with graded stiffness, written segment by segment.

``PlanarRod`` (docs/physics.md, sec. 3, planar restriction) whose segments in a
stiff region have ``EI``, ``EA`` and ``GA`` all times ``contrast`` (a stiffer
material of the same density): the wave speeds there are ``sqrt(contrast)``
times those of the rest, and so is the highest frequency of its elements.

It is a ``SegmentedModel``: its potential is a sum of segment energies, each
a function of the two nodes of its segment only, and its kinetic energy is
lumped at the nodes (a diagonal mass).  That is what an asynchronous
integrator needs (Lew, Marsden, Ortiz & West 2003, sec. 4): each element's
potential sampled at its own instants, each node drifting freely between the
kicks of the elements it belongs to.
"""

from __future__ import annotations

import abc

import jax.numpy as jnp
import numpy as np

from vibench._interfaces import BadInput
from vibench.models.rod2d import PlanarRod, segment_strains


class SegmentedModel(abc.ABC):
    """A separable model whose potential is a sum over segments of two neighbouring nodes.

    ``L = 1/2 v . M v - sum_e V_e(node_e, node_e+1)`` with ``M = mass_diagonal(prm)``
    diagonal and the same ``dof_per_node`` coordinates at every node, on a vector space.
    """

    nodes: int
    dof_per_node: int = 3

    @abc.abstractmethod
    def segment_energy(self, qa, qb, prm, seg):
        """Energies of the segments ``seg`` (an index array), from the coordinates of their
        first nodes ``qa`` and second nodes ``qb`` (shape ``(len(seg), dof_per_node)``)."""

    @abc.abstractmethod
    def mass_diagonal(self, prm): ...

    @abc.abstractmethod
    def reference_configuration(self, prm) -> np.ndarray:
        """The stress-free configuration (``n_coords``), where element frequencies are taken."""


def stiff_segments(nodes: int, start: float, extent: float) -> np.ndarray:
    """Which of the ``nodes - 1`` segments are stiff: those whose midpoint lies in
    ``[start, start + extent]`` (fractions of the length), and at least the one nearest
    the region's centre, so that a coarse mesh still has one."""
    mid = (np.arange(nodes - 1) + 0.5) / (nodes - 1)
    tol = 1e-12
    stiff = (mid >= start - tol) & (mid <= start + extent + tol)
    if not stiff.any():
        stiff[np.argmin(np.abs(mid - (start + 0.5 * extent)))] = True
    return stiff


class GradedRod(PlanarRod, SegmentedModel):
    """``PlanarRod`` with the segments ``stiff`` (a bool mask) ``contrast`` times stiffer."""

    def __init__(self, nodes: int, stiff):
        PlanarRod.__init__(self, nodes)
        stiff = np.asarray(stiff, dtype=bool)
        if stiff.shape != (self.nodes - 1,):
            raise BadInput(f"a rod of {self.nodes} nodes has {self.nodes - 1} segments; "
                           f"got a mask of shape {stiff.shape}")
        self.stiff = stiff

    def factors(self, prm):
        return jnp.where(jnp.asarray(self.stiff), prm["contrast"], 1.0)

    def segment_factors(self, prm):
        return self.factors(prm)

    def segment_energy(self, qa, qb, prm, seg):
        om, g1, g2 = segment_strains(qa, qb, self.h(prm))[:3]
        dens = prm["EI"] * om**2 + prm["EA"] * (g1 - 1.0) ** 2 + prm["GA"] * g2**2
        return 0.5 * self.h(prm) * self.factors(prm)[seg] * dens

    def strains(self, q, prm):
        g = q.reshape(self.nodes, 3)
        return segment_strains(g[:-1], g[1:], self.h(prm))[:3]

    def potential(self, q, prm):
        g = q.reshape(self.nodes, 3)
        return jnp.sum(self.segment_energy(g[:-1], g[1:], prm, np.arange(self.nodes - 1)))

    def reference_configuration(self, prm) -> np.ndarray:
        x = np.linspace(0.0, float(prm["length"]), self.nodes)
        return np.column_stack([np.zeros(self.nodes), x, np.zeros(self.nodes)]).reshape(-1)

    def static_key(self) -> tuple:
        return (type(self).__name__, self.n_dof, np.packbits(self.stiff).tobytes())
