"""Pre-flight: SUMO loads the scenario once before any training; its error is one line."""

from __future__ import annotations

import math
import re
import shutil
import time

import pytest

from pgmarl_sumo import sumo_nets
from pgmarl_sumo.cli.main import main
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.runs import sumo_run
from pgmarl_sumo.sumo.preflight import ScenarioInfo, check_scenario, sumo_error

NET = sumo_nets.scenario_dir("district10") / "district10.net.xml"
ROUTES = sumo_nets.scenario_dir("district10") / "district10.rou.xml"


def _cfg(folder, body: str, name: str = "s.sumocfg"):
    path = folder / name
    path.write_text(f"<configuration>\n{body}\n</configuration>\n")
    return path


def _input(routes: str | None = None) -> str:
    files = f'<net-file value="{NET}"/>' + (f'<route-files value="{routes}"/>' if routes else "")
    return f"<input>{files}</input>"


def _truncated_routes(folder):
    """The bundled routes cut at the first line end after 60 %: the break lies ~2000 s after the begin."""
    text = ROUTES.read_text()
    path = folder / "cut.rou.xml"
    path.write_text(text[: text.index("\n", int(len(text) * 0.6)) + 1])
    return path


BAD = {
    "unknown option": (lambda d: _cfg(d, _input() + '<gui><osg-view value="true"/></gui>'),
                       "No option with the name 'osg-view' exists"),
    "missing route file": (lambda d: _cfg(d, _input("nope.rou.xml")), "nope.rou.xml' is not accessible"),
    "truncated route file": (lambda d: _cfg(d, _input(str(_truncated_routes(d)))),
                             "(unexpected end of input|input ended before).*cut.rou.xml"),
    "network as scenario": (lambda d: shutil.copy(NET, d / "n.net.xml") and d / "n.net.xml",
                            "n.net.xml: a network, not a scenario: give a .sumocfg"),
    "no net-file": (lambda d: _cfg(d, f'<input><route-files value="{ROUTES}"/></input>'), "net-file"),
    "not a configuration": (lambda d: (d / "r.sumocfg").write_text("<routes/>") and d / "r.sumocfg",
                            "not a SUMO configuration"),
}


@pytest.mark.parametrize("case", [c for c in BAD if c != "no net-file"])
def test_check_scenario_turns_sumos_error_into_one_line(tmp_path, case):
    make, match = BAD[case]
    path = make(tmp_path)
    with pytest.raises(InputError, match=match) as err:
        check_scenario(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(str(path))


@pytest.mark.parametrize("case", [c for c in BAD if c != "not a configuration"])
def test_run_fails_fast_before_training_with_exit_2_and_no_output(tmp_path, capsys, monkeypatch, case):
    def no_training(*args, **kwargs):
        raise AssertionError("training started before the pre-flight refused the scenario")

    monkeypatch.setattr(sumo_run, "train_policy", no_training)
    make, match = BAD[case]
    path, out = make(tmp_path), tmp_path / "out"
    start = time.perf_counter()
    code = main(["run", str(path), "--strategies", "pgmarl,greedy", "--train-episodes", "1000000",
                 "--fleet", "2", "--tasks", "3", "--out", str(out), "--quiet"])
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("pgmarl-sumo: ")
    assert re.search(match, err)
    assert not out.exists()
    assert elapsed < 10, f"took {elapsed:.1f} s: training started before the pre-flight?"


def test_a_truncated_route_file_is_refused_although_its_first_steps_load(tmp_path):
    # The break lies far beyond SUMO's look-ahead: only reading every route at once finds it.
    path = _cfg(tmp_path, _input(str(_truncated_routes(tmp_path))))
    with pytest.raises(InputError, match="end of input|input ended"):
        check_scenario(path)


def test_a_scenario_that_passed_is_checked_again_once_a_file_it_names_changes(tmp_path):
    """The pre-flight is kept for the process only while the files stay as they were."""
    routes = tmp_path / "r.rou.xml"
    shutil.copy(ROUTES, routes)
    path = _cfg(tmp_path, _input(str(routes)))
    check_scenario(path)
    check_scenario(path)  # the kept answer
    routes.write_text(_truncated_routes(tmp_path).read_text())
    with pytest.raises(InputError, match="end of input|input ended"):
        check_scenario(path)
    with pytest.raises(InputError, match="No option"):  # other options: another check
        shutil.copy(ROUTES, routes)
        check_scenario(path, ["--no-such-option", "1"])


def test_scenario_info_reads_times_from_the_cfg_and_extra_args(tmp_path):
    plain = _cfg(tmp_path, _input(str(ROUTES)), "plain.sumocfg")
    assert check_scenario(plain) == ScenarioInfo(0.0, 1.0, math.inf, 300.0)
    timed = _cfg(tmp_path, _input() + '<time><begin value="7:00:00"/><end value="7:30:00"/>'
                 '<step-length value="0.5"/></time><processing><time-to-teleport value="-1"/></processing>',
                 "timed.sumocfg")
    info = check_scenario(timed)
    assert info == ScenarioInfo(25200.0, 0.5, 27000.0, -1.0) and not info.teleporting
    assert check_scenario(timed, ["--begin", "25260", "--time-to-teleport", "0"]) == ScenarioInfo(
        25260.0, 0.5, 27000.0, 0.0)
    assert check_scenario(plain, ["--time-to-teleport", "60"]).teleporting


def test_extra_args_are_checked_by_sumo(tmp_path):
    plain = _cfg(tmp_path, _input())
    with pytest.raises(InputError, match="No option with the name 'no-such-option' exists"):
        check_scenario(plain, ["--no-such-option", "1"])
    with pytest.raises(InputError, match="s.sumocfg: step-length: not a time: 'fast'"):
        check_scenario(plain, ["--step-length", "fast"])


def test_bundled_scenarios_pass(tmp_path):
    for name in sumo_nets.BUNDLED:
        assert check_scenario(sumo_nets.scenario_path(name)).begin_s == 0.0


def test_sumo_error_keeps_the_first_error_and_its_location():
    out = "Warning: a\nError: Bad thing.\n In file 'x.xml'\nError: Other.\nQuitting (on error)."
    assert sumo_error(out) == "Bad thing.; In file 'x.xml'"
    assert sumo_error("just this\n") == "just this"
    assert sumo_error("") == "SUMO failed without a message"


def test_the_pre_flight_writes_nothing_outside_its_folder(tmp_path, monkeypatch):
    """A configuration that names outputs of its own: the load run's outputs go to the pre-flight's folder."""
    monkeypatch.chdir(tmp_path)
    scenario = _cfg(tmp_path, _input(str(ROUTES)) + '<output><summary-output value="summary.xml"/>'
                    '<tripinfo-output value="trips.xml"/></output><report><log value="sumo.log"/></report>')
    check_scenario(scenario)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.sumocfg"]
