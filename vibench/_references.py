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


def cantilever_flutter(path: Path | None = None) -> pd.DataFrame:
    """Columns beta, u_cf, omega_cf, source: the copy above, or the file at ``path``."""
    if path is not None:
        return pd.read_csv(path)
    return pd.DataFrame(CANTILEVER_FLUTTER, columns=COLUMNS)
