"""Published reference values the verification compares with (checks, never inputs).

The project's reference data live in ``shared/reference/`` next to the project
root; where a checkout has no such folder, the few numbers needed are copied
here from ``shared/reference/cantilever_flutter.csv`` (Gregory & Paidoussis
1966; exact characteristic determinant; Beck's column at beta = 0, Paidoussis
1998 p. 123), to the decimals shown there.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

SHARED = Path(__file__).resolve().parents[2] / "shared" / "reference"

#: copy of cantilever_flutter.csv: beta, u_cf, omega_cf
CANTILEVER_FLUTTER = (
    (0.0, 4.478, 11.02),
    (0.1, 4.750, 14.22),
    (0.2, 5.591, 13.71),
    (0.5, 9.322, 26.50),
    (0.8, 13.493, 44.83),
)


def cantilever_flutter(path: Path | None = None) -> pd.DataFrame:
    """Columns beta, u_cf, omega_cf, source: the shared file, else the copy above."""
    path = SHARED / "cantilever_flutter.csv" if path is None else Path(path)
    if path.is_file():
        return pd.read_csv(path)
    df = pd.DataFrame(CANTILEVER_FLUTTER, columns=["beta", "u_cf", "omega_cf"])
    return df.assign(source="copy in vibench/_references.py of cantilever_flutter.csv")
