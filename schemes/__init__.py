"""Scheme plug-ins: one module per discretization, registered by entry points."""
