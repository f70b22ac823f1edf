"""Command line: ``vibench list | describe | run | stability | bench | compare | report``.

Exit codes: 0 success, 1 a run failed (or diverged), 2 bad input (the message
says what was wrong and what is allowed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from vibench._interfaces import BadInput

DEFAULT_OUT = Path("reports") / "bench"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors are bad input too: exit 2
        self.print_usage(sys.stderr)
        raise BadInput(message)


def _parse_sets(pairs: list[str]) -> dict[str, float]:
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise BadInput(f"--set expects key=value (a case parameter and a number); got {pair!r}")
        try:
            out[key.strip()] = float(value)
        except ValueError:  # a named choice; the case says whether it is one
            out[key.strip()] = value.strip()
    return out


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="vibench", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"vibench {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    lst = sub.add_parser("list", help="registered schemes, cases and studies")
    lst.add_argument("--json", action="store_true", help="as JSON")
    desc = sub.add_parser("describe", help="one case (its parameters, nodes, dt, steps and "
                                           "schemes) or one scheme (family, order, "
                                           "conservation, cases)")
    desc.add_argument("name", help="a case or scheme name (`vibench list` names them)")
    desc.add_argument("--json", action="store_true", help="as JSON")
    run = sub.add_parser("run", help="run one cell")
    run.add_argument("--case", required=True, metavar="NAME",
                     help="the case (`vibench describe CASE`: parameters and defaults)")
    run.add_argument("--scheme", required=True, metavar="NAME",
                     help="the scheme (`vibench list`; `vibench describe SCHEME`)")
    run.add_argument("--nodes", type=int, metavar="N",
                     help="node count (default: the case's; its allowed range in describe)")
    run.add_argument("--dt", type=float,
                     help="time step (default: the case's); the first step of an adaptive run")
    horizon = run.add_mutually_exclusive_group()
    horizon.add_argument("--steps", type=int, metavar="K",
                         help="number of steps (default: the case's)")
    horizon.add_argument("--t-final", type=float, metavar="T",
                         help="horizon instead of --steps: round(T / dt) steps")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="a case parameter (repeatable; `vibench describe CASE` lists them)")
    run.add_argument("--rtol", type=float, help="adaptive run (diffrax baselines)")
    run.add_argument("--atol", type=float, help="adaptive run (diffrax baselines)")
    run.add_argument("--reference", action="store_true",
                     help="also compute error_vs_reference (Dopri8, rtol=atol=1e-12)")
    run.add_argument("--repeats", type=int, default=1, help="timed runs (minimum reported)")
    run.add_argument("--json", action="store_true", help="the row as JSON (every digit)")
    run.add_argument("--out", type=Path, help="also store the cell in this results directory")
    stab = sub.add_parser("stability", help="linear stability of a tube case (critical flow speed)")
    stab.add_argument("--case", required=True, metavar="NAME",
                      help="a tube case (cantilever-flutter, supported-pipe, collapsible-tube, "
                           "garden-hose-3d)")
    stab.add_argument("--nodes", metavar="N[,N2,...]",
                      help="nodes (default: the case's); with --extrapolate a ladder of three "
                           "or more, comma-separated (default 17,33,65,129)")
    stab.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="a case parameter (repeatable)")
    stab.add_argument("--extrapolate", action="store_true",
                      help="run a node ladder (and, where the case has EA, GA and rhoI, a "
                           "stiffness ladder toward the inextensible limit) and report each "
                           "value's Richardson limit with an error estimate")
    stab.add_argument("--stiffness", metavar="F1,F2,F3",
                      help="with --extrapolate: factors multiplying EA and GA and dividing "
                           "rhoI (default 1,4,16,64); one factor: the node ladder only")
    stab.add_argument("--json", action="store_true", help="as JSON (with every rung)")
    bench = sub.add_parser("bench", help="the default grid (or a subset): table and report")
    bench.add_argument("--quick", action="store_true", help="a small grid (smoke test)")
    bench.add_argument("--full", action="store_true",
                       help="the full grid: longer horizons, every scheme on them (hours)")
    bench.add_argument("--out", type=Path, default=None,
                       help="result store (default reports/bench; reports/quick with --quick, "
                            "reports/full with --full)")
    bench.add_argument("--study", action="append", default=None, metavar="NAME",
                       help="only this study (repeatable); `vibench list` names them")
    bench.add_argument("--scheme", action="append", default=None, metavar="NAME",
                       help="only this scheme in every study (repeatable)")
    bench.add_argument("--case", action="append", default=None, metavar="NAME",
                       help="only cells of this case (repeatable)")
    bench.add_argument("--jobs", type=int, default=1,
                       help="worker processes of a local pool (default 1: in this process)")
    bench.add_argument("--executor", choices=("serial", "pool", "dask"), default=None,
                       help="where cells run (default: serial, or pool with --jobs > 1)")
    bench.add_argument("--scheduler", default=None, metavar="ADDR",
                       help="Dask scheduler address for --executor dask (tcp://host:port)")
    bench.add_argument("--no-report", action="store_true", help="store rows only")
    cmp_ = sub.add_parser("compare", help="conservation and accuracy regressions between "
                                          "two result stores (exit 1 on a degradation)")
    cmp_.add_argument("old", type=Path, help="the baseline store")
    cmp_.add_argument("new", type=Path, help="the store to check")
    cmp_.add_argument("--json", action="store_true", help="every judged value as JSON")
    rep = sub.add_parser("report", help="rebuild the report from stored results")
    rep.add_argument("dir", type=Path, help="a result store (for example reports/bench)")
    return p


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vibench")
    except PackageNotFoundError:
        return "unknown"


def _human(value) -> str:
    """A value for a reader: floats to 6 significant digits (``--json`` keeps every one)."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _measured_claims(scheme, case) -> list[str]:
    """The scheme's conservation claims on the case that the case measures (a momentum map
    where it reports momentum, a bounded energy where it reports the energy)."""
    claims = scheme.conserved(case.model)
    momentum = {"linear_momentum", "angular_momentum", "fluid_momentum"}
    if not getattr(case.model, "fluid", False):
        momentum.discard("fluid_momentum")
    return sorted(c for c in claims if ("momentum" in case.diagnostics and c in momentum)
                  or (c == "energy_bounded" and "energy" in case.diagnostics))


def describe(name: str) -> dict:
    """What ``vibench describe`` prints: a case's parameters, sizes and schemes, or a
    scheme's family, order, conservation and cases."""
    from vibench import _registry
    from vibench._interfaces import did_you_mean
    from vibench._runner import make_case

    cases, schemes = _registry.names("case"), _registry.names("scheme")
    if name in cases:
        cls = _registry.case_class(name)
        case = make_case(name, None, {})
        params = {}
        for key, prm in cls.parameters.items():
            allowed = (", ".join(prm.choices) if prm.choices is not None else
                       f"{'[' if prm.low_inclusive else '('}{prm.low:g}, {prm.high:g}]"
                       + (" integer" if prm.integer else ""))
            params[key] = {"default": prm.default, "meaning": prm.doc, "allowed": allowed}
        return {"case": name, "description": cls.description, "parameters": params,
                "nodes": {"default": case.nodes, "min": cls.min_nodes, "max": cls.max_nodes,
                          **({"fixed": cls.fixed_nodes} if cls.fixed_nodes else {})},
                "default_dt": cls.default_dt, "default_steps": cls.default_steps,
                "diagnostics": sorted(cls.diagnostics),
                "convergence_setup": cls.convergence or None,
                "schemes": [s for s in schemes if _registry.scheme(s).supports(case)]}
    if name in schemes:
        sch = _registry.scheme(name)
        runs = [c for c in cases if sch.supports(make_case(c, None, {}))]
        out = {"scheme": name, "description": sch.description, "family": sch.family,
               "temporal_order": sch.temporal_order, "symplectic": sch.symplectic,
               "adaptive": sch.adaptive, "peer": sch.peer,
               "model_kinds": sorted(sch.model_kinds),
               "conserves": {c: _measured_claims(sch, make_case(c, None, {})) for c in runs},
               "known_deviations": dict(sch.known_deviations), "cases": runs}
        if sch.unavailable():
            out["unavailable"] = sch.unavailable()
        return out
    raise BadInput(f"no case or scheme {name!r}; cases: {', '.join(cases)}; schemes: "
                   f"{', '.join(schemes)}" + did_you_mean(name, cases + schemes))


def cmd_describe(args) -> int:
    out = describe(args.name)
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    for key, value in out.items():
        if key == "parameters":
            print("parameters:")
            for k, p in value.items():
                print(f"  {k:12s} default {_human(p['default']):>12s}  allowed {p['allowed']}"
                      f"\n  {'':12s} {p['meaning']}")
        elif isinstance(value, dict) and value:
            print(f"{key}:")
            for k, v in value.items():
                shown = (", ".join(map(str, v)) or "(none measured)") if isinstance(v, list) else v
                print(f"  {k:18s} {shown}")
        elif isinstance(value, list):
            print(f"{key:16s} {', '.join(map(str, value)) or '(none)'}")
        else:
            print(f"{key:16s} {_human(value) if value is not None else '(none)'}")
    return 0


def cmd_list(args) -> int:
    from vibench import _registry

    rows = {plural: {n: c.description for n, c in _registry.available(kind).items()}
            for kind, plural in (("scheme", "schemes"), ("case", "cases"), ("study", "studies"))}
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for kind, entries in rows.items():
            print(f"{kind}:")
            for name, desc in entries.items():
                print(f"  {name:20s} {desc}")
    return 0


def _cell_from_args(args):
    from vibench._runner import Cell, check_step, make_case

    if args.repeats < 1:
        raise BadInput(f"--repeats must be >= 1; got {args.repeats}")
    for name in ("rtol", "atol"):
        val = getattr(args, name)
        if val is not None and not (math.isfinite(val) and val > 0):
            raise BadInput(f"--{name} must be a number > 0; got {val!r}")
    params = _parse_sets(args.set)
    case = make_case(args.case, args.nodes, params)  # validates case, nodes, parameters
    from vibench import _registry

    scheme = _registry.scheme(args.scheme)
    if (args.rtol or args.atol) and not scheme.adaptive:
        raise BadInput(f"scheme {scheme.name} has no adaptive mode; drop --rtol/--atol "
                       "(adaptive: the diffrax-* schemes)")
    dt = case.default_dt if args.dt is None else args.dt
    check_step(dt, args.steps)
    steps = args.steps
    if args.t_final is not None:
        if not (math.isfinite(args.t_final) and args.t_final > 0):
            raise BadInput(f"--t-final must be a number > 0; got {args.t_final!r}")
        steps = max(1, round(args.t_final / dt))
    return Cell(case.name, scheme.name, nodes=case.nodes, dt=dt, steps=steps,
                params=tuple(sorted(params.items())), rtol=args.rtol, atol=args.atol,
                reference=args.reference, repeats=args.repeats)


def cmd_run(args) -> int:
    cell = _cell_from_args(args)
    from vibench._results import ResultStore
    from vibench._worker import execute

    result = execute(cell.config())
    row = result["row"]
    if row.get("code_version") is None:  # the cell is not allowed: say why, store nothing
        raise BadInput(str(row["reason"]).removeprefix("bad input: "))
    if args.out is not None:
        import io

        import pandas as pd

        text = result["history"]
        ResultStore(args.out).add(row, None if text is None else pd.read_csv(io.StringIO(text)))
    if args.json:
        print(json.dumps(row, default=str))
    else:
        for key, value in row.items():
            if value is not None and key != "provenance":
                print(f"{key:28s} {_human(value)}")
    return 0 if row["status"] == "ok" else 1


def _numbers(text: str | None, what: str, kind=float) -> list | None:
    if text is None:
        return None
    try:
        return [kind(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise BadInput(f"{what} must be comma-separated numbers; got {text!r}") from None


def cmd_stability(args) -> int:
    import time

    from vibench import _registry
    from vibench._runner import make_case

    params = _parse_sets(args.set)
    ladder = _numbers(args.nodes, "--nodes", int)
    if ladder is not None and not args.extrapolate and len(ladder) != 1:
        raise BadInput("--nodes takes one number without --extrapolate; got "
                       f"{args.nodes!r}")
    if args.stiffness is not None and not args.extrapolate:
        raise BadInput("--stiffness needs --extrapolate")
    case = make_case(args.case, ladder[0] if ladder else None, params)
    if not hasattr(case, "stability"):
        have = [n for n in _registry.names("case")
                if hasattr(_registry.case_class(n), "stability")]
        raise BadInput(f"case {case.name} has no linear stability analysis; "
                       f"cases with one: {', '.join(have)}")
    from vibench._stability import NotExactInFlow

    if args.extrapolate:
        return _extrapolate(args, case, params, ladder)
    start = time.perf_counter()
    try:
        result = case.stability()
    except NotExactInFlow as err:
        raise BadInput(f"case {case.name} with these parameters has no flow-independent "
                       f"equilibrium to linearize about ({err}); a section that narrows "
                       "as it stretches (nu > 0) moves it") from err
    out = {"case": case.name, "nodes": case.nodes, "params": case.params, **result,
           "time_s": time.perf_counter() - start}
    if args.json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            shown = (", ".join(_human(v) for v in value) if isinstance(value, list)
                     else _human(value))
            print(f"{key:16s} {shown}")
    return 0


def _extrapolate(args, case, params, ladder) -> int:
    import time

    from vibench import _stability as st

    ladder = ladder or list(st.NODE_LADDER)
    factors = _numbers(args.stiffness, "--stiffness") or list(st.STIFFNESS_LADDER)
    if len(ladder) < 3 or len(set(ladder)) != len(ladder):
        raise BadInput(f"--nodes with --extrapolate takes three or more distinct node counts; "
                       f"got {args.nodes!r}")
    low, high = type(case).min_nodes, type(case).max_nodes
    if not all(low <= n <= high for n in ladder):
        raise BadInput(f"--nodes for case {case.name}: each between {low} and {high}; "
                       f"got {args.nodes!r}")
    if len(factors) == 2 or min(factors) <= 0:
        raise BadInput("--stiffness takes one factor (no stiffness ladder) or three or more, "
                       f"all > 0; got {args.stiffness!r}")

    def progress(rung):
        if not args.json:
            print(f"  nodes {rung['nodes']:4d}  factor {rung['factor']:g}  u_critical "
                  f"{rung['u_critical']}  ({rung['time_s']:.1f} s)", flush=True)

    start = time.perf_counter()
    try:
        out = st.stability_ladder(case.name, params, ladder, factors, progress=progress)
    except st.NotExactInFlow as err:
        raise BadInput(f"case {case.name} with these parameters has no flow-independent "
                       f"equilibrium to linearize about ({err})") from err
    out["time_s"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(out, default=str))
        return 0
    for qty, lim in out["extrapolated"].items():
        if lim is None:
            print(f"{qty:16s} (none on this ladder)")
            continue
        order = ", ".join(f"order in {w} {lim[k]:.2f}" for w, k in
                          (("nodes", "order_nodes"), ("stiffness", "order_stiffness"))
                          if lim[k] is not None)
        print(f"{qty:16s} {lim['value']:.10g} +- {lim['error']:.2g}  ({order or 'not asymptotic'})")
    print(f"{'time_s':16s} {out['time_s']:.1f}")
    return 0


def cmd_bench(args) -> int:
    from vibench._bench import bench
    from vibench._executors import make_executor

    grid = "quick" if args.quick else "full" if args.full else None
    out = args.out or (DEFAULT_OUT.with_name(grid) if grid else DEFAULT_OUT)
    kind = args.executor or ("pool" if args.jobs > 1 else "serial")
    if kind == "dask" and args.jobs != 1:
        raise BadInput("--jobs sets a local pool; with --executor dask the cluster's workers "
                       "run the cells")
    from vibench._bench import make_plan, studies

    # bad names (and --quick with --full) fail before anything starts
    make_plan(args.quick, args.scheme, args.case, args.full)
    studies(args.study)
    executor = make_executor(kind, args.jobs, args.scheduler)
    return bench(out, quick=args.quick, study_names=args.study, schemes=args.scheme,
                 cases=args.case, executor=executor, report=not args.no_report, full=args.full)


def cmd_report(args) -> int:
    from vibench._report import write_report
    from vibench._results import ResultStore

    if not (args.dir / ResultStore.ROWS).is_file():
        raise BadInput(f"{args.dir} holds no stored results "
                       f"(expected {args.dir / ResultStore.ROWS})")
    paths = write_report(args.dir)
    for p in paths.values():
        print(p)
    return 0


def cmd_compare(args) -> int:
    from vibench._compare import compare, summary

    result = compare(args.old, args.new)
    if args.json:
        print(result.findings.to_json(orient="records"))
    else:
        print(summary(result))
    return 0 if result.ok else 1


COMMANDS = {"list": cmd_list, "describe": cmd_describe, "run": cmd_run,
            "stability": cmd_stability, "bench": cmd_bench, "compare": cmd_compare,
            "report": cmd_report}


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except BadInput as err:
        print(f"vibench: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vibench: interrupted; stored cells are kept, run again to resume",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
