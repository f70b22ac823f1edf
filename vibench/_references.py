"""Published reference values the verification compares with (checks, never inputs).

The project's reference data live in ``shared/reference/`` next to the project
root; the numbers the suite needs are copied here, digit for digit, from
``shared/reference/cantilever_flutter.csv`` (Gregory & Paidoussis 1966: the
exact characteristic determinant, 7 digits; Beck's column at beta = 0,
Paidoussis 1998 p. 123, 4 digits), so that a checkout without that folder
checks and reports the same values.  ``tests/test_tubes.py`` asserts that the
copy equals the shared file wherever the file is present.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

SHARED = Path(__file__).resolve().parents[2] / "shared" / "reference"

_EXACT = ("exact characteristic determinant of eta''''+u^2 eta''+2 sqrt(beta) u eta_t'+eta_tt=0, "
          "clamped-free (50-digit power series)")
#: copy of cantilever_flutter.csv: beta, u_cf, omega_cf, source
CANTILEVER_FLUTTER = (
    (0.0, 4.4779, 11.02, "Beck column limit u_cf^2 = 20.05 (Paidoussis 1998 p.123); "
                         "Galerkin 16 modes; 4 digits"),
    (0.1, 4.749897, 14.21710, _EXACT),
    (0.2, 5.591404, 13.71470, "exact characteristic determinant; Paidoussis 1998 p.112 gives "
                              "about 5.6"),
    (0.5, 9.322418, 26.49733, "exact characteristic determinant"),
    (0.8, 13.493131, 44.82978, "exact characteristic determinant"),
)
COLUMNS = ["beta", "u_cf", "omega_cf", "source"]

#: the cantilever's lowest frequencies at u = 0 (lambda L = 1.8751, 4.6941, 7.8548;
#: Thomson, App. D; docs/physics.md, sec. 8)
CANTILEVER_OMEGA_U0 = (3.51601527, 22.03449156, 61.69721441)
#: the pinned-pinned pipe's at u = 0: (n pi)^2
PINNED_OMEGA_U0 = tuple((n * math.pi) ** 2 for n in (1, 2, 3))
#: divergence speeds of the supported pipe, independent of beta (Paidoussis & Issid 1974)
DIVERGENCE = {"pinned-pinned": math.pi, "clamped-clamped": 2 * math.pi}


def half_unit(value: float, exact: bool = False, source: str = "") -> float:
    """Half a unit in the last digit of a published value: its own rounding (0 for a
    value given in closed form).  Where the source states its significant digits
    ("4 digits": Beck's column, from ``u_cf^2 = 20.05``), half a unit in the last of
    those; else in the last printed decimal."""
    import re

    if exact:
        return 0.0
    stated = re.search(r"(\d+) digits", source or "")
    if stated:
        digits = int(stated.group(1))
        return 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1)
    text = repr(float(value))
    decimals = len(text.split(".")[1]) if "." in text and "e" not in text else 0
    return 0.5 * 10.0 ** (-decimals)


def cantilever_flutter(path: Path | None = None) -> pd.DataFrame:
    """Columns beta, u_cf, omega_cf, source: the copy above, or the file at ``path``."""
    if path is not None:
        return pd.read_csv(path)
    return pd.DataFrame(CANTILEVER_FLUTTER, columns=COLUMNS)
