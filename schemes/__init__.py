"""Scheme plug-ins: one module per discretization, registered by entry points.

Importing any of them first imports ``vibench._jax``: float64, the persistent
compilation cache and equinox's error mode (``EQX_ON_ERROR``, which equinox reads
once, when diffrax first imports it) are set before a scheme module imports diffrax.
"""

import vibench._jax  # noqa: F401
