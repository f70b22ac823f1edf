"""Every command a developer or CI runs: ``nox -s tests`` (default), bench, report, lint."""

import os

import nox

nox.options.sessions = ["tests"]
nox.options.reuse_existing_virtualenvs = True

# float64 everywhere; a persistent compilation cache so reruns skip XLA compiles
ENV = {
    "JAX_ENABLE_X64": "1",
    "JAX_COMPILATION_CACHE_DIR": os.path.join(os.path.dirname(__file__), ".jax_cache"),
    "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    "MPLBACKEND": "Agg",
}


@nox.session
def tests(session):
    """The test suite, conformance run over every registered scheme and case included."""
    session.install("-e", ".[test]")
    session.run("pytest", *session.posargs, env=ENV)


@nox.session
def bench(session):
    """The default benchmark: results table, provenance and report under reports/bench/."""
    session.install("-e", ".")
    session.run("vibench", "bench", *session.posargs, env=ENV)


@nox.session
def report(session):
    """Rebuild the report from stored results (no re-running)."""
    session.install("-e", ".")
    session.run("vibench", "report", *(session.posargs or ["reports/bench"]), env=ENV)


@nox.session
def lint(session):
    session.install("ruff")
    session.run("ruff", "check", "vibench", "schemes", "cases", "tests", "noxfile.py")
