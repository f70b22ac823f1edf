"""The public conformance suite (``vibench.conformance``) over every registered scheme and case.

A new scheme or case plug-in gets these checks for free; an outside scheme's
own CI runs the same with ``parametrize_with_checks(schemes=[...])``.
"""

from vibench.conformance import parametrize_with_checks


@parametrize_with_checks()
def test_conformance(check):
    check()


def test_representative_checks_leave_the_other_members_to_the_slow_session(monkeypatch):
    from vibench import _registry
    from vibench.conformance import _first_choices, checks

    mark = parametrize_with_checks(cases=["garden-hose-3d", "free-rod-2d"], names=["row"])
    slow = {p.values[0].id for p in mark.args[1] if any(m.name == "slow" for m in p.marks)}
    rows = checks(cases=["garden-hose-3d"], names=["row"])
    assert _registry.case_class("garden-hose-3d").representative_checks == {"row"}
    # the hose's rows: each family's declared representative in the default session
    fast = {c.scheme for c in rows if c.id not in slow}
    assert fast == {s for s in (c.scheme for c in rows)
                    if _registry.get("scheme", s).representative}
    assert {_registry.get("scheme", s).family for s in fast} == {
        _registry.get("scheme", c.scheme).family for c in rows}
    assert len(slow) == len(rows) - len(fast) > 0
    # a case that declares none keeps every member's row in the default session
    assert not any("free-rod-2d" in i for i in slow)
    # a family that declares no representative keeps all its members
    tsit5 = _registry.get("scheme", "diffrax-tsit5")
    monkeypatch.setattr(tsit5, "representative", False)
    kept = _first_choices(rows)["garden-hose-3d"]
    assert kept == fast - {"diffrax-tsit5"} | {
        c.scheme for c in rows if _registry.get("scheme", c.scheme).family == tsit5.family}
