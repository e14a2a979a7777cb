"""Fuzzing every importer against the contract of issue 13 (harness: ``tests/fuzzing.py``).

Each importer (BVH, H-Anim X3D, CSV, key-frame JSON) loads seeded mutants of real files
(``../shared/data``) and of files humocap writes, in a child process under a memory cap:
only :class:`humocap.errors.FileFormatError` naming the file and a line or field, no
load over 5 s, no crash, and what loads is finite and within the memory budget.  A failing
case is saved under the test's tmp folder (named in the failure) to replay alone.  The
first tests show that the harness does catch each kind of failure.

A bigger campaign with the counts in ``benchmarks/RESULTS.md``: ``benchmarks/bench_fuzz.py``.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import fuzzing
import numpy as np
import pytest

from humocap.errors import FileFormatError, HumocapError

#: Mutants per importer here (CI); the benchmark runs more.
CASES = 200


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, list[fuzzing.Case]]:
    if not fuzzing.SHARED_DATA.is_dir():
        pytest.fail(f"real test data not found at {fuzzing.SHARED_DATA} (CI provides ../shared/data)")
    return fuzzing.seeds(tmp_path_factory.mktemp("seeds"))


# ============================================================================ the harness is live
def _good(path: str):
    raise FileFormatError(path, "planted: a proper error", line=1)


def _raw_value_error(path: str):
    raise ValueError("planted: a raw ValueError")


def _hang(path: str):
    time.sleep(60)


def _huge_allocation(path: str):
    return np.ones(2**31)                                  # 16 GiB: over the cap


def _crash(path: str):
    os.kill(os.getpid(), signal.SIGSEGV)


def _no_place(path: str):
    raise FileFormatError(path, "planted: an error with neither line nor field")


def _no_file(path: str):
    raise FileFormatError("elsewhere.txt", "planted: names another file", line=3)


def _humocap_error(path: str):
    raise HumocapError("planted: not a FileFormatError")


PLANTED = {"raw ValueError": (_raw_value_error, "raw exception", "ValueError"),
           "hang": (_hang, "hang", "hang"),
           "huge allocation": (_huge_allocation, "raw exception", "MemoryError"),
           "crash": (_crash, "crash", "crash"),
           "no line or field": (_no_place, "error without a line or field", "FileFormatError"),
           "another file": (_no_file, "error without the file", "FileFormatError"),
           "HumocapError": (_humocap_error, "raw exception", "HumocapError")}


@pytest.mark.parametrize("planted", sorted(PLANTED))
def test_the_harness_catches_a_planted_bad_loader(tmp_path, planted):
    """One bad case among good ones: reported with its input saved, and the cases after
    it still run (a new child after a hang or a crash)."""
    bad, kind, type_ = PLANTED[planted]
    calls = {"bad": bad}
    target = fuzzing.Target("planted", ".x", lambda p: calls.get(Path(p).stem, _good)(p))
    cases = [fuzzing.Case("good1", b"1"), fuzzing.Case("bad", b"the input \x00\xff"),
             fuzzing.Case("good2", b"2"), fuzzing.Case("good3", b"3")]
    report = fuzzing.run(target, cases, tmp_path, timeout=1.0)
    print(report.summary())
    assert report.tried == 4
    assert report.outcomes["FileFormatError"] >= 3                     # the good ones, after too
    (violation,) = report.violations
    assert (violation["case"], violation["kind"], violation["type"]) == ("bad", kind, type_)
    saved = Path(violation["saved"])
    assert saved.read_bytes() == b"the input \x00\xff" and saved.is_relative_to(tmp_path)
    assert kind in saved.with_suffix(".x.txt").read_text()


def test_a_good_loader_passes_and_the_default_limits_are_the_contracts(tmp_path):
    target = fuzzing.Target("fine", ".x", _good)
    report = fuzzing.run(target, [fuzzing.Case(f"c{i}", b"x") for i in range(20)], tmp_path)
    assert report.violations == [] and report.outcomes == {"FileFormatError": 20}
    assert fuzzing.TIMEOUT == 5.0 and fuzzing.MEMORY_CAP <= 2**30


def test_a_bad_result_is_reported(tmp_path):
    target = fuzzing.Target("nan", ".x", lambda p: float("nan"),
                            check=lambda r: "not finite" if r != r else None)
    report = fuzzing.run(target, [fuzzing.Case("a", b"x")], tmp_path)
    assert [v["kind"] for v in report.violations] == ["bad result"]


def test_mutants_are_seeded_and_use_every_mutation(seeds):
    target = fuzzing.targets()["keys"]
    a = fuzzing.mutants(target, seeds["keys"], 300, seed=3)
    b = fuzzing.mutants(target, seeds["keys"], 300, seed=3)
    assert [c.data for c in a] == [c.data for c in b]
    used = {op for c in a for op in c.name.rsplit("-", 1)[1].split("+")}
    assert used == set(fuzzing.MUTATIONS)
    assert sum(c.data != seeds["keys"][0].data for c in a) > 280


# ============================================================================ the importers
@pytest.mark.parametrize("name", ["bvh", "x3d", "csv"])
def test_importer_meets_the_contract_on_mutated_files(seeds, tmp_path, name):
    target = fuzzing.targets()[name]
    report = fuzzing.run(target, fuzzing.mutants(target, seeds[name], CASES, seed=7), tmp_path)
    print(report.summary())
    assert report.violations == [], report.summary()
    # both paths are exercised: some mutants load, most are refused
    assert report.outcomes["loaded"] >= CASES // 100 and report.outcomes["FileFormatError"] >= CASES // 2


def key_file_reproducers(seed: fuzzing.Case) -> list[fuzzing.Case]:
    """The inputs issue 13 names for key files, made from a seed humocap wrote."""
    text = seed.data.decode()
    euler = text.index('"euler": {"')
    value = text.index("[", euler) + 1
    return [fuzzing.Case(name, data.encode("utf-8", "surrogateescape")) for name, data in [
        ("fps_10e400", text.replace('"fps": 25.0', '"fps": 1' + "0" * 400, 1)),
        ("n_frames_5000_digits", text.replace('"n_frames": 40', '"n_frames": ' + "9" * 5000, 1)),
        ("n_frames_1e9", text.replace('"n_frames": 40', '"n_frames": 1000000000', 1)),
        ("euler_disagrees", text[:value] + "2.5, " + text[value:].split(",", 1)[1]),
        ("nested", '{"a": ' + "[" * 100_000 + "]" * 100_000 + "}"),
        ("not_utf8", text.replace('"notes": "fuzz seed"', '"notes": "\udce9"', 1)),
        ("blank", "  \n"),
    ]]


def test_key_frame_files_meet_the_contract_on_mutated_files(seeds, tmp_path):
    """humocap.io.keyframes.load (another module's): the same contract."""
    target = fuzzing.targets()["keys"]
    cases = key_file_reproducers(seeds["keys"][0])
    cases += fuzzing.mutants(target, seeds["keys"], CASES, seed=7)
    report = fuzzing.run(target, cases, tmp_path)
    print(report.summary())
    assert report.violations == [], report.summary()
