"""Any bytes given to a reader give a parsed result or the one-line InputError: no traceback, no hang."""

from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pgmarl_sumo.core.closures import parse_close_option
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.policy_file import load_policy
from pgmarl_sumo.grid.maps import load_scenarios
from pgmarl_sumo.sumo.rerouters import load_closures
from pgmarl_sumo.sumo.tasks import read_tasks

FUZZ = settings(max_examples=150, deadline=5000, suppress_health_check=[HealthCheck.function_scoped_fixture])
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4),
    max_leaves=30,
)
CELL = st.lists(st.one_of(st.integers(-3, 12), st.integers(), st.floats(-1, 12), st.floats(), st.booleans()),
                min_size=0, max_size=3)
COORD = st.one_of(st.integers(0, 3), st.integers(0, 3).map(float), st.floats(0, 3), st.booleans(),
                  st.integers(2**63, 2**70), st.sampled_from([math.inf, -math.inf, math.nan]))
NEAR_VALID = st.fixed_dictionaries({  # an open 3x4 map: only the cell values decide
    "map": st.just(["....", "....", "...."]),
    "agents": st.lists(st.lists(COORD, min_size=2, max_size=2), min_size=1, max_size=2),
    "tasks": st.lists(st.lists(COORD, min_size=2, max_size=2), min_size=1, max_size=2),
})
SCENARIO = st.fixed_dictionaries({
    "map": st.lists(st.text(alphabet=".#x", min_size=0, max_size=6), min_size=0, max_size=5),
    "agents": st.lists(CELL, max_size=4),
    "tasks": st.lists(CELL, max_size=4),
})


def one_line(exc: InputError) -> None:
    assert str(exc) and "\n" not in str(exc)


def _read(reader, path, data: bytes):
    path.write_bytes(data)
    try:
        return reader(path)
    except InputError as exc:
        one_line(exc)
        return None


@FUZZ
@given(data=st.binary(max_size=400))
def test_scenario_reader_bytes(tmp_path, data):
    _read(load_scenarios, tmp_path / "s.json", data)


@FUZZ
@given(doc=JSON | st.builds(lambda s: {"scenarios": s},
                            st.lists(NEAR_VALID | SCENARIO | JSON, min_size=0, max_size=3)))
def test_scenario_reader_json(tmp_path, doc):
    out = _read(load_scenarios, tmp_path / "s.json", json.dumps(doc).encode())
    for s, item in zip(out or [], doc["scenarios"] if out else [], strict=True):
        cells = [v for name in ("agents", "tasks") for pair in item[name] for v in pair]
        assert all(type(v) is int for v in cells), "a float or bool cell was accepted"
        assert s.agents.tolist() == item["agents"] and s.tasks.tolist() == item["tasks"]


@FUZZ
@given(data=st.binary(max_size=300) | st.text(alphabet="tAB0123456789.-@:,\n\"\r inf", max_size=200)
       .map(lambda t: ("target,begin_s,end_s\n" + t).encode()))
def test_closures_csv(tmp_path, data):
    _read(load_closures, tmp_path / "c.csv", data)


XML = st.builds(
    lambda begin, end, tag, target: (
        f'<additional><rerouter id="r" edges="E"><interval begin="{begin}" end="{end}">'
        f'<{tag} id="{target}"/></interval></rerouter></additional>'),
    st.text(alphabet="0123456789.-einfa", max_size=6), st.text(alphabet="0123456789.-einfa", max_size=6),
    st.sampled_from(["closingReroute", "closingLaneReroute", "destProbReroute", "x"]),
    st.text(alphabet="AB01_-#", max_size=6),
)


@FUZZ
@given(data=st.binary(max_size=300) | XML.map(str.encode))
def test_closures_xml(tmp_path, data):
    _read(load_closures, tmp_path / "c.xml", data)


@FUZZ
@given(text=st.text(max_size=40) | st.from_regex(r"-?[A-Z0-9#_]{0,5}@-?[0-9.e]{0,6}:[0-9.einf]{0,6}",
                                                 fullmatch=True))
def test_close_option(text):
    try:
        c = parse_close_option(text)
    except InputError as exc:
        one_line(exc)
    else:
        assert c.begin_s < c.end_s


@pytest.fixture(scope="module")
def network():
    from pgmarl_sumo.sumo.adapter import load_network
    from pgmarl_sumo.sumo_nets import scenario_path

    return load_network(scenario_path())


@FUZZ
@given(data=st.binary(max_size=300) | st.lists(
    st.tuples(st.text(alphabet="t0123", max_size=3), st.sampled_from(["A0B0", "B0C0", "ZZ", ""]),
              st.sampled_from(["10", "-1", "nan", "inf", "1e9", "x", ""]),
              st.sampled_from(["5", "-10", "nan", "inf", "", "1e3"])), max_size=4)
    .map(lambda rows: ("task_id,edge,pos,service_s\n" + "".join(",".join(r) + "\n" for r in rows)).encode()))
def test_tasks_csv(tmp_path, network, data):
    tasks = _read(lambda p: read_tasks(p, network), tmp_path / "t.csv", data)
    for t in tasks or []:
        assert np.isfinite(t.pos) and np.isfinite(t.service_s) and t.service_s >= 0


def _npz(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


ARRAYS = st.one_of(
    st.builds(lambda n, v: np.full((n, 144, 5), v), st.integers(0, 3), st.floats()),
    st.builds(lambda shape: np.zeros(shape), st.lists(st.integers(0, 4), max_size=3).map(tuple)),
)


@FUZZ
@given(data=st.binary(max_size=400) | st.builds(
    lambda q, meta: _npz({"q.npy": _npy(q), "meta.npy": _npy(np.array(json.dumps(meta)))}), ARRAYS,
    JSON | st.fixed_dictionaries({"format_version": st.just(1), "q": JSON, "rewards": JSON})))
def test_policy_reader(tmp_path, data):
    out = _read(load_policy, tmp_path / "p.npz", data)
    if out is not None:
        policy, _ = out
        assert np.isfinite(policy.q).all() and policy.q.shape[0] >= 1


def test_a_policy_that_claims_gigabytes_is_refused_unexpanded(tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("q.npy", _npy(np.zeros((2000, 144, 5))))
        z.writestr("meta.npy", _npy(np.array("{}")))
    assert path.stat().st_size < 100_000
    with pytest.raises(InputError, match="expands to"):
        load_policy(path)
