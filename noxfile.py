"""Every command a developer or CI runs: ``nox -s tests`` (default), bench, speed, report,
lint, docs."""

import glob
import os

import nox

HERE = os.path.dirname(os.path.abspath(__file__))

nox.options.sessions = ["tests"]
nox.options.reuse_existing_virtualenvs = True

# float64 everywhere; vibench keeps its persistent compilation cache here for every
# session (it defaults to ~/.cache/vibench/jax when run outside nox)
ENV = {
    "JAX_ENABLE_X64": "1",
    "JAX_COMPILATION_CACHE_DIR": os.path.join(HERE, ".jax_cache"),
    "MPLBACKEND": "Agg",
}

#: the test suite on two worker processes (pytest-xdist); a case's conformance tests
#: share a worker (``--dist loadgroup``), so its compiled code is built once there
WORKERS = ["-n", "2", "--dist", "loadgroup"]
#: one BLAS thread per worker: two workers on two cores, each with a thread pool the
#: size of the machine, spend a third of the linear theory's eigenvalue scans waiting
ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: the quick grid's committed store: CI's regression gate on conservation and accuracy
BASELINE = os.path.join("reports", "baseline")


def install(session, *args):
    """``pip install`` without byte-compiling every installed module: jax, scipy, pandas,
    matplotlib and dask take about 20 s of a fresh session's 35 s install to compile,
    and Python compiles the modules a run imports on first import anyway."""
    session.install("--no-compile", *args)


@nox.session
def tests(session):
    """The test suite (the conformance run over every registered scheme and case included),
    then the regression gate: the quick grid against the committed baseline store."""
    install(session, "-e", ".[test]")
    session.run("pytest", *WORKERS, *session.posargs, env=ENV | ONE_THREAD)
    if session.posargs:  # a chosen subset of the tests: no gate
        return
    fresh = os.path.join(session.create_tmp(), "quick")
    session.run("vibench", "bench", "--quick", "--jobs", "2", "--no-report", "--out", fresh,
                env=ENV)
    session.run("vibench", "compare", BASELINE, fresh, env=ENV)


@nox.session
def verify(session):
    """The slow verification runs (``-m slow``, each 20 to 50 s of SE(3) or dense
    compilation): the 3-D hose against the hanging-pipe equation and its in-plane
    boundary against the planar one, the SE(3) tube's temporal order for every scheme,
    the SE(3) tubes' smoke rows of the schemes that are not their family's
    representative, the SE(3) tubes' colored Jacobians, the structured Kvaerno5
    against diffrax's dense one, the HTML report in headless Chromium (where
    installed).  CI runs it after ``tests``."""
    install(session, "-e", ".[test]")
    session.run("pytest", *WORKERS, "-m", "slow", *session.posargs, env=ENV | ONE_THREAD)


@nox.session
def peer(session):
    """The optional peer code (pyelastica): its own tests and its conformance checks.

    Apart from ``tests`` so that the test session needs no peer install; CI runs both."""
    install(session, "-e", ".[test,peer]")
    session.run("python", "-c", "import elastica")  # a missing peer fails here, not as skips
    session.run("pytest", *WORKERS, "tests/test_peer.py", "tests/test_conformance.py",
                "-k", "test_peer or pyelastica", *session.posargs, env=ENV | ONE_THREAD)


@nox.session
def bench(session):
    """The default benchmark on two workers: table, provenance and report under
    reports/bench/ (arguments go to ``vibench bench``)."""
    # the peer code (pyelastica) is an optional plug-in: installed for the bench only
    install(session, "-e", ".[peer]")
    session.run("vibench", "bench", "--jobs", "2", *session.posargs, env=ENV)


#: ``nox -s speed -- --compare`` fails when a benchmark's best time (the least
#: noisy statistic on a shared machine) is this much slower than the stored run
COMPARE_FAIL = "min:25%"


@nox.session
def speed(session):
    """The speed benchmarks of the compiled step loops (pytest-benchmark), saved under
    reports/benchmarks/.  ``-- --compare``: compare them with the previous stored run and
    fail on a regression beyond ``COMPARE_FAIL``."""
    install(session, "-e", ".[test]")
    speed = ["pytest", "tests/benchmarks", "-m", "speed", "-p", "no:cacheprovider",
             "--benchmark-storage=file://reports/benchmarks", "--benchmark-autosave",
             "--benchmark-json=reports/benchmarks/latest.json", "--benchmark-columns=min,mean,max"]
    stored = sorted(glob.glob(os.path.join(HERE, "reports", "benchmarks", "*", "*.json")))
    if "--compare" in session.posargs and stored:
        speed += ["--benchmark-compare", f"--benchmark-compare-fail={COMPARE_FAIL}"]
    elif "--compare" in session.posargs:
        session.log("no stored benchmark run to compare with: this run becomes the first")
    session.run(*speed, env=ENV)


@nox.session
def baseline(session):
    """Rewrite the regression gate's baseline store (the quick grid) after an intended change."""
    install(session, "-e", ".")
    session.run("vibench", "bench", "--quick", "--jobs", "2", "--no-report", "--out", BASELINE,
                env=ENV)


@nox.session
def report(session):
    """Rebuild the report from stored results (no re-running)."""
    install(session, "-e", ".")
    session.run("vibench", "report", *(session.posargs or ["reports/bench"]), env=ENV)


@nox.session
def lint(session):
    install(session, "ruff")
    session.run("ruff", "check", "vibench", "schemes", "cases", "tests", "noxfile.py")


@nox.session
def docs(session):
    """The documentation site (``mkdocs.yml``, ``docs/``) with warnings as errors, into
    ``site/`` (or the directory given after ``--``)."""
    install(session, "-e", ".[docs]")
    out = session.posargs[0] if session.posargs else os.path.join(HERE, "site")
    session.run("mkdocs", "build", "--strict", "--site-dir", out)
