"""The bounded reader: every reader of a user's file stops at its limit while reading, whatever it is."""

from __future__ import annotations

import io
import json
import os
import zipfile

import numpy as np
import pytest

from pgmarl_sumo.core.closures import read_csv
from pgmarl_sumo.core.errors import InputError
from pgmarl_sumo.core.policy_file import load_policy
from pgmarl_sumo.core.validation import MAX_TABLE_BYTES, read_json, read_limited, read_xml
from pgmarl_sumo.grid.maps import load_scenarios
from pgmarl_sumo.runs.sumo_run import config_from_manifest
from pgmarl_sumo.runs.sweep import load_sweep
from pgmarl_sumo.sumo.fleet_def import read_vtype
from pgmarl_sumo.sumo.rerouters import load_closures

#: every reader of a user's file, by the name it gives the file and the suffix it needs
READERS = [(read_csv, ".csv"), (load_closures, ".xml"), (load_scenarios, ".json"),
           (config_from_manifest, ".json"), (load_sweep, ".toml"), (read_vtype, ".xml"),
           (load_policy, ".npz")]


def test_read_limited_reads_up_to_the_limit_and_no_further(tmp_path):
    path = tmp_path / "f"
    path.write_bytes(b"x" * 10)
    assert read_limited(path, "file", 10) == b"x" * 10
    with pytest.raises(InputError, match="f: file is over the"):
        read_limited(path, "file", 9)
    with pytest.raises(InputError, match="nope: file not found"):
        read_limited(tmp_path / "nope", "file")
    with pytest.raises(InputError, match="cannot read the file"):
        read_limited(tmp_path, "file")


@pytest.mark.parametrize(("reader", "suffix"), READERS)
def test_an_endless_file_stops_at_the_limit(tmp_path, reader, suffix):
    """A symlink to /dev/zero passes any check by stat (size 0); the reader stops at its limit."""
    link = tmp_path / f"zero{suffix}"
    link.symlink_to("/dev/zero")
    with pytest.raises(InputError, match="over the .* MiB limit") as exc:
        reader(link)
    assert "\n" not in str(exc.value) and str(link) in str(exc.value)


@pytest.mark.parametrize(("reader", "suffix"), READERS)
def test_a_fifo_without_a_writer_does_not_block(tmp_path, reader, suffix):
    fifo = tmp_path / f"pipe{suffix}"
    os.mkfifo(fifo)
    with pytest.raises(InputError):
        reader(fifo)


def test_a_pipe_is_read_like_a_file(tmp_path):
    r, w = os.pipe()
    os.write(w, b"target,begin_s,end_s\nE4F4,1,2\n")
    os.close(w)
    try:
        assert [c.target for c in read_csv(f"/proc/self/fd/{r}")] == ["E4F4"]
    finally:
        os.close(r)


def test_json_nested_past_the_depth_is_one_line(tmp_path):
    path = tmp_path / "m.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested deeper than 16 levels"):
        read_json(path, "manifest")
    path.write_text(json.dumps({"config": [[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]}))
    with pytest.raises(InputError, match="nested deeper"):
        config_from_manifest(path)


def test_xml_is_bounded_and_malformed_xml_named(tmp_path):
    path = tmp_path / "a.xml"
    path.write_text("<additional>" + " " * MAX_TABLE_BYTES + "</additional>")
    with pytest.raises(InputError, match="closures file is over the 2 MiB limit"):
        load_closures(path)
    path.write_text("<additional><rerouter>")
    with pytest.raises(InputError, match="a.xml: malformed XML"):
        read_xml(path)


def _npz_with_header(path, shape: tuple[int, ...]) -> None:
    """A policy file whose q.npy header claims ``shape`` but holds a few bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    meta = io.BytesIO()
    np.save(meta, np.array(json.dumps({"format_version": 1})))
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("q.npy", header.getvalue() + b"\0" * 64)
        z.writestr("meta.npy", meta.getvalue())


def test_an_array_header_claiming_more_than_its_member_holds_is_refused(tmp_path):
    path = tmp_path / "p.npz"
    _npz_with_header(path, (1000, 144, 5, 100_000))  # 536 GiB of float64
    with pytest.raises(InputError, match="q.npy: its header claims 576000000000 bytes"):
        load_policy(path)
