"""Studies of the garden hose on SE(3): ``whirl``, ``section`` and ``in-plane``.

- ``whirl``: the hanging hose at its default flow (1.2 u_cf) from a small
  whirling start to its limit cycle (t ~ 2) and after; centreline histories
  for the 3-D picture.  It compares families, so it takes each family's
  representative (``AbstractScheme.representative``): one run costs a
  Runge-Kutta baseline minutes on this model.
- ``section``: its collapsible variant, a soft hose whose section narrows as it
  stretches and flattens as it bends (collapsible-tube's flow, beta = 0.5, u =
  2), 8 nodes: the volume constraint under a changing section.  With EA = 3e2
  at 16 nodes, or EA = 1e2 (collapsible-tube's) with gravity, the hose
  diverges by t ~ 0.15-0.4 under every scheme (measured): an instability of
  the narrowing section, not a numerical one.
- ``in-plane``: the planar cantilever at the same nodes and parameters on the
  planar model and on the SE(3) model: critical speeds and out-of-plane motion
  (on the full grid, ``vibench bench --full``).
"""

from __future__ import annotations

from typing import ClassVar, final

from vibench import _report as rp
from vibench._report import Image, Para, Table
from vibench._runner import Cell
from vibench._study import AbstractStudy, Plan
from vibench.conformance import CHECK_FRAMES, smoke_setup

CASE = "garden-hose-3d"
#: past the growth to the limit cycle (t ~ 2) by about ten of its periods
WHIRL_T, WHIRL_DT = 3.0, 1e-4
WHIRL_FRAMES = 401
#: the ``scene`` study's ladder on the whirl, (nodes, dt), for the unconditionally stable
#: symplectic variational schemes (the ladder's steps are past the explicit limit, 2e-4 here): the
#: Richardson limits of the limit cycle over 24, 32, 48 nodes at dt 1e-3 (there its time
#: error is below 1e-4 relative: measured against spacetime-vi at 1e-4) and candidates at
#: dt 4e-3.  It stops at 48: at 64 nodes the model's regularization (EA = GA = 1e4, rhoI =
#: 1e-4) has a shear-rotation mode (omega ~ 1e4) that flutters from u = 6.01, below the
#: case's u = 7.58 (the bending flutter's u_cf is 6.32-6.33 from 16 to 48 nodes)
WHIRL_LADDER = ((16, 4e-3), (24, 4e-3), (32, 4e-3), (48, 4e-3), (24, 1e-3), (32, 1e-3),
                (48, 1e-3))
WHIRL_COLUMNS = ["scheme", "nodes", "dt", "steps", "status",
                 "wall_time_s", "compile_time_s", "newton_iterations", "energy_balance_error",
                 "volume_error", "rotation_drift", "case_u", "case_tip_amplitude"]
SECTION = (("nu", 0.3), ("chi", 0.5), ("EA", 1e3), ("GA", 1e3), ("rhoI", 1e-3),
           ("beta", 0.5), ("u", 2.0), ("amplitude", 0.05))
SECTION_NODES, SECTION_DT, SECTION_STEPS = 8, 1e-4, 5000
SECTION_COLUMNS = ["scheme", "nodes", "dt", "steps", "status", "wall_time_s", "compile_time_s",
                   "volume_error", "energy_balance_error", "rotation_drift"]
#: the cases' verification stiffness, no gravity
IN_PLANE = (("beta", 0.2), ("u", 5.0), ("EA", 1e5), ("GA", 1e5), ("rhoI", 1e-5),
            ("amplitude", 1e-3))
IN_PLANE_NODES, IN_PLANE_DT, IN_PLANE_STEPS = 16, 1e-5, 2000
IN_PLANE_COLUMNS = ["case", "scheme", "nodes", "status", "case_u_critical", "case_kind",
                    "case_out_of_plane", "case_tip_amplitude"]


@final
class Whirl(AbstractStudy):
    name: ClassVar[str] = "whirl"
    title: ClassVar[str] = "The garden hose whirling in space"
    question: ClassVar[str] = (
        "Above its critical speed the hanging hose grows into a three-dimensional limit "
        "cycle: do the families agree on it, and at what cost?")
    description: ClassVar[str] = "hanging hose at 1.2 u_cf to its limit cycle (3-D picture)"
    order: ClassVar[int] = 70
    histories: ClassVar[bool] = True

    def cells(self, plan: Plan) -> list[Cell]:
        """The Runge-Kutta representative at the case's nodes and ``WHIRL_DT`` (an adaptive
        pair at rtol 1e-6 took 45 000 steps where 30 000 fixed ones hold it: the step is
        set by stability, the shear-rotation mode), and the model's linear theory there.
        The variational family's run at those nodes is the ladder's first rung (the
        searches), at a step the schemes explicit in the strains do not take; the full
        grid adds every family's representative at ``WHIRL_DT``."""
        if plan.quick or not plan.has_case(CASE):
            return []  # minutes per Runge-Kutta run: the quick grid leaves it out
        steps = int(round(WHIRL_T / WHIRL_DT))
        case = plan.case(CASE)
        return [Cell(CASE, None, task="stability", study=self.name)] + [
            Cell(CASE, s.name, dt=WHIRL_DT, steps=steps, frames=WHIRL_FRAMES, study=self.name)
            for s in plan.representatives(CASE) if s.within_budget(case, steps)
            and (plan.full or s.family != "variational")]

    def searches(self, plan: Plan):
        """The scene ladder of each unconditionally stable symplectic variational scheme
        (the ladder's steps are past the explicit limit): its coarsest-step cell first,
        and the rest of the ladder where that run is ok (a scheme the step does not suit
        fails once, not six times)."""
        if plan.quick or not plan.has_case(CASE):
            return []

        def cell(s, n, dt):  # the whirl's frames: the two steps at n nodes share a loop
            return Cell(CASE, s.name, nodes=n, dt=dt, steps=int(round(WHIRL_T / dt)),
                        frames=WHIRL_FRAMES, study=self.name)

        def search(s, rungs):
            (row,) = yield [cell(s, *rungs[0])]
            if row.get("status") == "ok" and len(rungs) > 1:
                yield [cell(s, *r) for r in rungs[1:]]

        out = []
        for s in plan.supporting(CASE, where=lambda s: s.family == "variational"
                                 and s.symplectic and s.unconditionally_stable):
            rungs = [(n, dt) for n, dt in WHIRL_LADDER
                     if s.within_budget(plan.case(CASE, n), int(round(WHIRL_T / dt)))]
            if rungs:
                out.append(search(s, rungs))
        return out

    def blocks(self, rows, store):
        from vibench import _plotting as plots
        from vibench._animation import whirl_gif
        from vibench._runner import make_case

        linear = rows[rows["scheme"].isna()] if "scheme" in rows.columns else rows.iloc[:0]
        rows = rows[rows["scheme"].notna()] if "scheme" in rows.columns else rows
        blocks: list = [Table(rp.present(rows, WHIRL_COLUMNS))]
        # the pictures: every scheme that ran the case's own nodes, at its largest step
        # (the other runs are the scene study's ladder)
        nodes = make_case(CASE, None, {}).nodes
        rows = rows[(rp.floats(rows, "nodes") == nodes) & rows["status"].astype(object).eq("ok")]
        if len(rows):
            step = rp.floats(rows, "dt")
            rows = rows.loc[step.groupby(rows["scheme"].astype(str)).idxmax()]
        u, u_c = rp.floats(rows, "case_u").dropna(), rp.floats(linear, "case_u_critical").dropna()
        if len(u) and len(u_c):
            blocks.append(Para(
                f"Flow speed u = {rp.fmt_value(u.iloc[0])}, "
                f"{rp.fmt_value(u.iloc[0] / u_c.iloc[0])} times the critical speed u_cf = "
                f"{rp.fmt_value(u_c.iloc[0])} of the model's own linearization about its "
                "hanging equilibrium. `case_tip_amplitude`: the largest distance of the tip "
                "from the hanging axis; the cost is `wall_time_s` (compile excluded) for the "
                "whole run. The Runge-Kutta representative runs at dt = "
                f"{WHIRL_DT:g} (its stability limit is below 1.25e-4 here), the implicit "
                f"symplectic schemes the `scene` study's ladder from {nodes} nodes and dt = "
                "4e-3, a step the schemes explicit in the strains do not take (the pictures: "
                f"each scheme at the case's {nodes} nodes, its largest step). The ladder "
                "(nodes, dt): "
                + ", ".join(f"({n}, {dt:g})" for n, dt in WHIRL_LADDER) + "."))
        hist = rp.history_frame(store, rows)
        n, horizon = rp.unique_text(rows, "nodes"), rp.unique_text(rows, "t_final")
        where = CASE + (f", {n} nodes" if n else "") + (f", t = {horizon}" if horizon else "")
        if rp.has_values(hist, "case_r0_x"):  # no centreline stored: no chart of nothing
            blocks.append(Image(f"{CASE}-whirl", f"{CASE}: the motion in space",
                                plots.whirl_chart(hist, f"{where}: growth to the limit cycle")))
        blocks.append(rp.Animation(
            f"{CASE}-whirl-motion",
            f"{CASE}: the centreline over time, each family's representative side by side "
            "(the floor shows its shadow; the thin line, the tip's recent path)",
            lambda path: whirl_gif(hist, path, CASE)))
        if rp.has_values(hist, "energy_balance_error"):
            blocks.append(Image(f"{CASE}-whirl-energy-balance", f"{CASE}: energy balance",
                                plots.energy_history(hist, f"{where}: energy balance",
                                                     column="energy_balance_error")))
        return blocks + rp.failure_blocks(rows)


@final
class Section(AbstractStudy):
    name: ClassVar[str] = "section"
    title: ClassVar[str] = "The hose with a strain-dependent section"
    question: ClassVar[str] = (
        "When the section narrows as the hose stretches and flattens as it bends, which "
        "schemes keep the fluid's volume?")
    description: ClassVar[str] = "collapsible hose on SE(3): volume under a changing section"
    order: ClassVar[int] = 71
    histories: ClassVar[bool] = True

    def cells(self, plan: Plan) -> list[Cell]:
        # quick: the conformance suite's smoke nodes and frames (the tests' executables)
        nodes, steps, frames = ((smoke_setup(CASE)[0], 200, CHECK_FRAMES) if plan.quick
                                else (SECTION_NODES, SECTION_STEPS, None))
        # the quick grid (the regression gate) and the full grid: the default grid leaves
        # it (about 30 s of SE(3) compiles) to them
        if not plan.has_case(CASE) or not (plan.quick or plan.full):
            return []
        case = plan.case(CASE, nodes, SECTION)
        return [Cell(CASE, s.name, nodes=nodes, dt=SECTION_DT, steps=steps, params=SECTION,
                     frames=frames, study=self.name)
                for s in plan.representatives(CASE, nodes, SECTION)
                if s.within_budget(case, steps)]

    def blocks(self, rows, store):
        from vibench import _plotting as plots

        blocks: list = [
            Para("The section narrows as the tube stretches and gives under bending, "
                 "`A = A0 |Gamma|^(-2 nu) / (1 + chi (Omega_2^2 + Omega_3^2))` (a "
                 "phenomenological bending loss, quadratic in the curvature: not Brazier's "
                 "ovalization, whose perimeter-preserving flattening loses area at order "
                 "kappa^4; vibench/models/tube3d.py). The variational "
                 "schemes solve the volume constraint `Q = A |Gamma|` in every step; the "
                 "baselines hold it at acceleration level only, so their residual drifts."),
            Table(rp.present(rows, SECTION_COLUMNS))]
        hist = rp.history_frame(store, rows)
        n, horizon = rp.unique_text(rows, "nodes"), rp.unique_text(rows, "t_final")
        where = CASE + (f", {n} nodes" if n else "") + (f", t = {horizon}" if horizon else "")
        if rp.has_values(hist, "volume_error"):
            blocks.append(Image(f"{CASE}-section-volume", f"{CASE}: volume error over time",
                                plots.volume_history(hist, f"{where}: volume (changing section)")))
        return blocks + rp.failure_blocks(rows)


@final
class InPlane(AbstractStudy):
    name: ClassVar[str] = "in-plane"
    title: ClassVar[str] = "The 3-D model restricted to a plane"
    question: ClassVar[str] = (
        "Started in a plane without gravity, does the SE(3) hose stay in it and flutter at "
        "the planar model's critical speed?")
    description: ClassVar[str] = "planar cantilever on the planar and the SE(3) model"
    order: ClassVar[int] = 72

    def cells(self, plan: Plan) -> list[Cell]:
        # the full grid only (about 30 s of the default grid's 15 minutes): the test suite
        # checks the same restriction (tests/test_spatial.py, and nox -s verify the 3-D
        # model's boundary against the planar one's)
        if plan.quick or not plan.full:
            return []
        planar = IN_PLANE + (("gravity", 0.0), ("motion", "planar"))
        out = []
        for case, params in ((CASE, planar), ("cantilever-flutter", IN_PLANE)):
            found = plan.supporting(case, IN_PLANE_NODES, params,
                                    where=lambda s: s.representative and s.symplectic)
            out += [Cell(case, s.name, nodes=IN_PLANE_NODES, dt=IN_PLANE_DT,
                         steps=IN_PLANE_STEPS, params=params, study=self.name)
                    for s in found[:1]]
            # each model's linear theory at the same nodes and parameters
            out.append(Cell(case, None, nodes=IN_PLANE_NODES, params=params, task="stability",
                            study=self.name))
        return out

    def blocks(self, rows, store):
        blocks: list = [
            Para("The clamped-free cantilever at the same nodes and parameters on the planar "
                 "model (`cantilever-flutter`) and on the SE(3) model (`garden-hose-3d` with "
                 "`gravity = 0`, `motion = planar`): critical speeds of each model's own "
                 "linearization, and the largest out-of-plane coordinate (z and the "
                 "quaternions' out-of-plane parts) the 3-D run reached from in-plane data."),
            Table(rp.present(rows, IN_PLANE_COLUMNS))]
        linear = rows[rows["scheme"].isna()] if "scheme" in rows.columns else rows.iloc[:0]
        u_c = {str(c): rp.floats(g, "case_u_critical").dropna()
               for c, g in linear.groupby(linear["case"].astype(str))}
        planar, spatial = u_c.get("cantilever-flutter"), u_c.get(CASE)
        if planar is not None and spatial is not None and len(planar) and len(spatial):
            rel = spatial.iloc[0] / planar.iloc[0] - 1.0
            blocks.append(Para(f"u_cf(3-D) / u_cf(planar) - 1 = {rel:.1e}."))
        return blocks + rp.failure_blocks(rows)
