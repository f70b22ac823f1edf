"""The physics, shared by every case and scheme (docs/physics.md, secs. 1-3, 7)."""

import vibench._jax  # noqa: F401  (float64)
from vibench.models.graded_rod import GradedRod, SegmentedModel
from vibench.models.rod2d import PlanarRod
from vibench.models.stretch3 import StretchingTube3
from vibench.models.tube2d import PlanarTube
from vibench.models.tube3d import SpatialTube

__all__ = ["GradedRod", "PlanarRod", "PlanarTube", "SegmentedModel", "SpatialTube",
           "StretchingTube3"]
