import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True, scope="session")
def _strict_float64():
    # float64 and strict dtype promotion, as the compiled paths assume
    with jax.numpy_dtype_promotion("strict"):
        yield


def _drift_converges(case, scheme, columns, *, dt, steps, **cell):
    """Each of ``columns`` (a drift the scheme does not conserve) of ``scheme`` at ``dt`` and
    ``dt / 2``, same horizon, shrinks at least at the scheme's declared order less the
    conformance suite's tolerance: it is truncation error, not a defect that stays O(1)."""
    from vibench import _registry
    from vibench._runner import Cell, run_cell
    from vibench.conformance import ORDER_TOLERANCE

    rows = [run_cell(Cell(case, scheme, dt=dt / k, steps=k * steps, **cell))[0] for k in (1, 2)]
    for r in rows:
        assert r["status"] == "ok", r["reason"]
    declared = _registry.get("scheme", scheme).temporal_order
    for col in [columns] if isinstance(columns, str) else columns:
        order = np.log2(rows[0][col] / rows[1][col])
        assert order >= declared - ORDER_TOLERANCE, (
            f"{col}: {rows[0][col]:.2e} -> {rows[1][col]:.2e}, order {order:.2f}")
    return rows


@pytest.fixture
def drift_converges():
    """``drift_converges(case, scheme, column, dt=..., steps=..., **cell) -> rows``."""
    return _drift_converges
