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
