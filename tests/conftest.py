import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True, scope="session")
def _strict_float64():
    # float64 and strict dtype promotion, as the compiled paths assume
    with jax.numpy_dtype_promotion("strict"):
        yield
