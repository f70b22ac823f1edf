"""vibench: benchmark and verification suite for discretizations of fluid-conveying tubes.

Public API.  Importing vibench is light: no matplotlib, no JAX compilation,
no plug-in imports (the registry loads plug-ins lazily).
"""

from vibench._interfaces import (
    AbstractCase,
    AbstractModel,
    AbstractScheme,
    BadInput,
    Parameter,
    Trajectory,
)
from vibench._schema import COLUMNS, HISTORY_COLUMNS
from vibench._study import AbstractStudy, Plan

__all__ = [
    "COLUMNS",
    "HISTORY_COLUMNS",
    "AbstractCase",
    "AbstractModel",
    "AbstractScheme",
    "AbstractStudy",
    "BadInput",
    "Parameter",
    "Plan",
    "Trajectory",
]
__version__ = "0.1.0"
