"""JAX settings every compiled path relies on: float64 throughout.

Imported (for its side effect) by every module that builds JAX arrays, so
importing ``vibench`` itself stays free of JAX.
"""

import jax

jax.config.update("jax_enable_x64", True)
