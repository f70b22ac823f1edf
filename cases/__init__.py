"""Case plug-ins: one module per test problem, registered by entry points."""
