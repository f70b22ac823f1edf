"""The command line: the contracts of docs/cli.md, bad input, resume."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from vibench.cli import main

KEYS = {"case", "scheme", "nodes", "dt", "steps", "status", "reason", "wall_time_s",
        "compile_time_s", "energy_error", "energy_drift", "momentum_error",
        "angular_momentum_error", "volume_error", "error_vs_reference"}


def test_list_json_names_every_plugin_with_a_description(capsys):
    assert main(["list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert len(listing["schemes"]) >= 7 and {"stretch3", "free-rod-2d"} <= set(listing["cases"])
    assert {"long", "convergence", "dt-limit", "critical-speed"} <= set(listing["studies"])
    assert all(isinstance(d, str) and d for kind in listing.values() for d in kind.values())


def test_run_json_has_the_contract_keys_and_nulls_what_does_not_apply(capsys):
    code = main(["run", "--case", "stretch3", "--scheme", "symplectic-euler", "--steps", "50",
                 "--json"])
    row = json.loads(capsys.readouterr().out)
    assert code == 0 and KEYS <= set(row)
    assert row["status"] == "ok" and row["momentum_error"] is None
    assert row["code_version"] and row["provenance"]["x64"] is True
    assert row["volume_error"] is None and row["case_x_star"] < 0


@pytest.mark.parametrize("argv, allowed", [
    (["--case", "no-such-case", "--scheme", "spacetime-vi"], "known cases: cantilever-flutter"),
    (["--case", "stretch3", "--scheme", "no-such"], "known schemes: diffrax-dopri5"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--dt", "-1"], "> 0"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--nodes", "1"], "3 <= nodes"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--set", "EA=stiff"],
     "must be a number"),
    (["--case", "supported-pipe", "--scheme", "spacetime-vi", "--set", "ends=hinged"],
     "allowed: pinned-pinned, clamped-clamped, clamped-pinned"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--set", "not-a-pair"], "key=value"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--set", "EA=-5"], "allowed: (0"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--set", "nope=1"], "allowed: EA"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--steps", "0"], ">= 1"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--rtol", "1e-6"], "adaptive"),
    (["--case", "free-rod-2d", "--scheme", "spacetime-vi", "--nodes", "x"], "invalid int"),
])
def test_bad_input_exits_2_and_says_what_is_allowed(argv, allowed, capsys):
    assert main(["run", *argv]) == 2
    assert allowed in capsys.readouterr().err


def test_failing_run_is_data_with_exit_1(capsys):
    # Heun is unstable for the rod's undamped stiff modes at this step
    code = main(["run", "--case", "free-rod-2d", "--scheme", "diffrax-heun", "--nodes", "8",
                 "--dt", "2e-3", "--steps", "4000", "--json"])
    row = json.loads(capsys.readouterr().out)
    assert code == 1 and row["status"] == "unstable" and row["reason"]
    assert row["failed_step"] is not None and row["energy_error"] is None


def test_bench_of_an_unknown_case_is_bad_input_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["bench", "--quick", "--case", "no-such", "--out", str(out)]) == 2
    assert "allowed: cantilever-flutter" in capsys.readouterr().err
    assert not out.exists()


def test_bench_on_two_grids_at_once_is_bad_input(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["bench", "--quick", "--full", "--out", str(out)]) == 2
    assert "--quick and --full are two grids" in capsys.readouterr().err
    assert not out.exists()


def test_report_on_a_directory_without_results_is_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no stored results" in capsys.readouterr().err


def _rows(out):
    path = out / "results.jsonl"
    lines = path.read_text().splitlines() if path.is_file() else []
    return {json.loads(x)["cell_id"]: x for x in lines if x.strip()}


def test_interrupted_bench_resumes_without_recomputing_or_losing_cells(tmp_path):
    out = tmp_path / "b"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # a child of a background job inherits an ignored SIGINT: the child turns Ctrl-C
    # back into KeyboardInterrupt before it runs the command line
    start = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler);"
             f" sys.argv = ['vibench', 'bench', '--quick', '--case', 'stretch3', '--scheme',"
             f" 'spacetime-vi', '--scheme', 'symplectic-euler', '--scheme', 'diffrax-tsit5',"
             f" '--out', {str(out)!r}];"
             " runpy.run_module('vibench', run_name='__main__')")
    cmd = [sys.executable, "-c", start]
    log = open(tmp_path / "first.log", "w")
    proc = subprocess.Popen(cmd, env=env, stderr=log, stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    while len(_rows(out)) < 3:  # a few stored cells, then Ctrl-C
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=120)
    log.close()
    assert proc.returncode == 130
    before = _rows(out)
    assert len(before) >= 3
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"{len(before)} stored" in done.stderr
    after = _rows(out)
    assert all(after[cid] == line for cid, line in before.items())  # none recomputed or lost
    assert len(after) > len(before)
    assert (out / "report.md").is_file() and (out / "report.html").is_file()
    assert (out / "results.csv").is_file() and (out / "provenance.json").is_file()


@pytest.mark.parametrize(("argv", "allowed"), [
    (["--case", "free-rod-2d"], "cases with one: cantilever-flutter"),
    (["--case", "cantilever-flutter", "--nodes", "2"], "4 <= nodes"),
    (["--case", "cantilever-flutter", "--set", "beta=1.5"], "allowed: [0, 0.99]"),
    (["--case", "cantilever-flutter", "--nodes", "17,33"], "takes one number"),
    (["--case", "cantilever-flutter", "--extrapolate", "--nodes", "17,33"],
     "three or more distinct"),
    (["--case", "cantilever-flutter", "--extrapolate", "--nodes", "17,x"],
     "comma-separated numbers"),
    (["--case", "cantilever-flutter", "--extrapolate", "--stiffness", "1,4"],
     "one factor (no stiffness ladder) or three or more"),
    (["--case", "cantilever-flutter", "--stiffness", "1,4,16"], "needs --extrapolate"),
])
def test_stability_bad_input_exits_2(argv, allowed, capsys):
    assert main(["stability", *argv]) == 2
    assert allowed in capsys.readouterr().err


def test_version_and_help_text_for_every_option(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.startswith("vibench ")
    from vibench.cli import _parser

    sub = next(a for a in _parser()._actions if a.dest == "command")
    for name, parser in sub.choices.items():
        for action in parser._actions:
            if action.dest != "help":
                assert action.help, f"vibench {name} {action.option_strings or action.dest}"


@pytest.mark.parametrize("argv, hint", [
    (["run", "--case", "free-rod-2", "--scheme", "spacetime-vi"], "did you mean 'free-rod-2d'"),
    (["run", "--case", "free-rod-2d", "--scheme", "spacetime-v"], "did you mean 'spacetime-vi'"),
    (["run", "--case", "free-rod-2d", "--scheme", "spacetime-vi", "--set", "EAA=1"],
     "did you mean 'EA'"),
    (["run", "--case", "supported-pipe", "--scheme", "spacetime-vi", "--set",
      "ends=pinned-pined"], "did you mean 'pinned-pinned'"),
    (["describe", "cantilever-fluter"], "did you mean 'cantilever-flutter'"),
])
def test_a_mistyped_name_or_key_gets_the_closest_match(argv, hint, capsys):
    assert main(argv) == 2
    assert hint in capsys.readouterr().err


def test_describe_a_case_and_a_scheme(capsys):
    assert main(["describe", "cantilever-flutter", "--json"]) == 0
    case = json.loads(capsys.readouterr().out)
    assert case["parameters"]["beta"]["allowed"] == "[0, 0.99]"
    assert case["parameters"]["outlet_law"]["allowed"] == "prescribed, outflow"
    assert case["nodes"]["default"] == 16 and "spacetime-vi" in case["schemes"]
    assert main(["describe", "spacetime-vi", "--json"]) == 0
    scheme = json.loads(capsys.readouterr().out)
    assert scheme["temporal_order"] == 2 and scheme["symplectic"] is True
    assert "free-rod-2d" in scheme["cases"]
    assert {"linear_momentum", "angular_momentum"} <= set(scheme["conserves"]["free-rod-2d"])
    assert main(["describe", "free-rod-2d"]) == 0  # the human form
    assert "default_dt" in capsys.readouterr().out


def test_a_missing_peer_says_how_to_install_it(monkeypatch, capsys):
    from vibench.schemes import pyelastica_verlet

    monkeypatch.setattr(pyelastica_verlet, "available", lambda: False)
    assert main(["run", "--case", "free-rod-2d", "--scheme", "pyelastica-verlet"]) == 2
    assert "pip install 'vibench[peer]'" in capsys.readouterr().err
