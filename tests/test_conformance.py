"""The public conformance suite (``vibench.conformance``) over every registered scheme and case.

A new scheme or case plug-in gets these checks for free; an outside scheme's
own CI runs the same with ``parametrize_with_checks(schemes=[...])``.
"""

from vibench.conformance import parametrize_with_checks


@parametrize_with_checks()
def test_conformance(check):
    check()
