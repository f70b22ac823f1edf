"""Entry-point registry: lazy listing, clear errors, broken plug-ins isolated."""

import subprocess
import sys

import pytest

from vibench import AbstractCase, AbstractScheme, AbstractStudy, BadInput, _registry

SCHEMES = {"spacetime-vi", "symplectic-euler", "diffrax-heun", "diffrax-tsit5",
           "diffrax-dopri5", "diffrax-dopri8", "diffrax-kvaerno5"}


def test_all_plugins_are_registered():
    assert SCHEMES <= set(_registry.names("scheme"))
    assert {"stretch3", "free-rod-2d"} <= set(_registry.names("case"))
    assert {"long", "convergence", "scaling", "long-time", "critical-speed"} <= set(
        _registry.names("study"))


def test_classes_match_their_registered_names():
    for name, cls in _registry.available("scheme").items():
        assert issubclass(cls, AbstractScheme) and cls.name == name and cls.description
    for name, cls in _registry.available("case").items():
        assert issubclass(cls, AbstractCase) and cls.name == name and cls.description
    for name, cls in _registry.available("study").items():
        assert issubclass(cls, AbstractStudy) and cls.name == name and cls.description
        assert cls.title and cls.question.endswith("?")


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(BadInput, match="known schemes: .*spacetime-vi"):
        _registry.get("scheme", "no-such-scheme")
    with pytest.raises(BadInput, match="known cases: .*stretch3"):
        _registry.get("case", "no-such-case")


def test_import_is_light_and_listing_imports_no_plugin():
    code = ("import sys, vibench; from vibench import _registry; _registry.names('scheme');"
            "bad = [m for m in ('jax', 'matplotlib', 'diffrax', 'vibench.schemes.spacetime_vi',"
            " 'vibench.studies.long')"
            " if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_broken_plugin_warns_and_hides_nothing_else(monkeypatch):
    class Broken:
        name = "broken"

        def load(self):
            raise ImportError("missing dependency")

    eps = dict(_registry._entry_points("scheme"))
    eps["broken"] = Broken()
    monkeypatch.setattr(_registry, "_entry_points", lambda kind: eps)
    _registry._load.cache_clear()
    with pytest.warns(UserWarning, match="broken"):
        loaded = _registry.available("scheme")
    assert SCHEMES <= set(loaded) and "broken" not in loaded
    _registry._load.cache_clear()


#: the stiff rod of the long-time study (64 nodes, axial CFL limit h / c = 1.6e-4)
STIFF = {"EA": 1e4, "GA": 1e4, "stretch": 0.0}


def test_a_scheme_declared_unconditionally_stable_steps_six_times_past_the_explicit_limit():
    """Every scheme that declares ``unconditionally_stable`` runs the stiff rod at dt 1e-3
    (six times the explicit limit) to the end with its energy held; the trapezoidal
    scheme, explicit in the strains there, does not."""
    from vibench._runner import Cell, run_cell

    declared = [s for s in _registry.names("scheme")
                if getattr(_registry.get("scheme", s), "unconditionally_stable", False)]
    assert "spacetime-vi-midpoint" in declared
    for name in [*declared, "spacetime-vi"]:
        if _registry.scheme(name).unavailable():
            continue
        row, _ = run_cell(Cell("free-rod-2d", name, nodes=64, dt=1e-3, steps=300,
                               params=tuple(sorted(STIFF.items()))))
        if name in declared:
            assert row["status"] == "ok", (name, row["reason"])
            assert row["energy_error"] <= 1e-2, (name, row["energy_error"])
        else:
            assert row["status"] != "ok", name
