"""humocap.batch: the jobs' results against the library's own functions, serial against a
LocalCluster of 2 worker processes bit for bit, a worker killed mid-batch, poisoned inputs
(one that raises, one that kills every worker that runs it), a crashed batch resumed, the
command line.  Clips are the shared BVH files cut to a few frames."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from humocap import Motion
from humocap.advice import suggest_keys
from humocap.batch import JOBS, Unit, execute, local_client, run
from humocap.batch.jobs import stem
from humocap.cli import main as cli_main
from humocap.errors import HumocapError
from humocap.io import bvh
from humocap.io.files import TEMP_MARK
from humocap.study import glitch_joints, load_clip, records, study_clip

ROOT = Path(__file__).resolve().parents[1]
BVH = ROOT.parent / "shared" / "data" / "bvh"
PARAMS = {"everys": (6, 12), "methods": ("slerp", "nlerp"), "bounds": (5.0,)}


def cut(src: Path, frames: int, dest: Path) -> Path:
    """The first ``frames`` frames of a shared clip, as a BVH file of its own."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)        # the unit guesses of some clips
        skeleton, m = bvh.load(src)
    off = None if m.offsets is None else m.offsets[:frames]
    bvh.save(dest, skeleton, Motion(m.root_positions[:frames], m.rotations[:frames], m.fps, skeleton, off))
    return dest


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> list[Path]:
    """Six short clips (two at 120 fps, so also resampled), every one of different content."""
    d = tmp_path_factory.mktemp("clips")
    names = ["ad_cmu1_jumping_jacks_30fps", "ad_fair1_dab_30fps", "cmu_131_01_walk",
             "cmu_131_03_hop", "ad_cartwheel_clean", "cmu_01_01_original_cgspeed"]
    return [cut(BVH / f"{n}.bvh", 60 + 8 * i, d / f"{n}.bvh") for i, n in enumerate(names)]


@pytest.fixture(scope="module")
def client():
    c = local_client(2, allowed_failures=1)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def serial(clips, tmp_path_factory) -> dict[str, bytes]:
    out = tmp_path_factory.mktemp("serial")
    result = run("study", clips, out, params=PARAMS, serial=True, progress=False)
    assert result.ok and result.done == len(clips)
    return {i.output: (out / i.output).read_bytes() for i in result.items}


def results_of(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in out.glob("*.study.json")}


def worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


# ----------------------------------------------------------------------------- the jobs
def test_a_study_result_holds_what_study_clip_measures(clips, serial, tmp_path):
    clip = clips[2]                                     # cmu_131_01_walk: 120 fps, so also at 30
    name = next(n for n in serial if n.startswith(clip.stem + "."))
    studies = records.loads(serial[name].decode(), name, source=str(clip))
    assert [s.name for s in studies] == [clip.stem, clip.stem + "@30fps"]
    for s, fps in zip(studies, (None, 30.0)):
        for every in (6, 12, 18):                        # 18: the report's spacing is always studied
            assert s.by_every[every] == study_clip(clip, every, ("slerp", "nlerp"), resample_fps=fps)
        assert [(a.bound_deg, a.method) for a in s.advice] == [(5.0, "slerp"), (5.0, "nlerp")]
    # the same clip and settings give the same name; other settings, another
    again = run("study", [clip], tmp_path, params=PARAMS, serial=True, progress=False)
    other = run("study", [clip], tmp_path, params={**PARAMS, "everys": (6,)}, serial=True, progress=False)
    assert again.items[0].output == name and other.items[0].output != name


def test_the_study_report_covers_every_clip(clips, tmp_path):
    result = run("study", clips[:2], tmp_path, params=PARAMS, serial=True, progress=False)
    text = (tmp_path / "study.md").read_text(encoding="utf-8")
    assert result.outputs == [tmp_path / "study.md"]
    assert text.startswith("# Key-frame study") and "## Conclusion" in text
    for c in clips[:2]:
        assert c.stem in text


def test_export_writes_what_humocap_export_writes(clips, tmp_path):
    for to in ("bvh", "glb", "csv"):
        result = run("export", [clips[0]], tmp_path / "batch", params={"to": to}, serial=True, progress=False)
        assert result.ok and result.items[0].output.endswith("." + to)
        direct = tmp_path / f"direct.{to}"
        assert cli_main(["export", str(clips[0]), "--to", str(direct)]) == 0
        assert (tmp_path / "batch" / result.items[0].output).read_bytes() == direct.read_bytes()


def test_suggest_gives_suggest_keys_of_the_clip_without_its_glitches(clips, tmp_path):
    clip = clips[3]                                     # cmu_131_03_hop: its thumbs flip
    result = run("suggest", [clip], tmp_path, params={"max_error": 4.0}, serial=True, progress=False)
    doc = json.loads((tmp_path / result.items[0].output).read_text())
    _, motion = load_clip(clip)
    keep = [j for j in range(len(motion.skeleton)) if j not in glitch_joints(motion)]
    assert doc["kind"] == "mocap" and doc["n_frames"] == len(motion) == 84
    assert doc["frames"] == suggest_keys(motion, 4.0, "slerp", joints=keep)


def test_bad_jobs_parameters_and_inputs_are_named(clips, tmp_path):
    with pytest.raises(HumocapError, match="job: expected one of check, detect, export, study, suggest"):
        run("track", clips, tmp_path, serial=True)
    with pytest.raises(HumocapError, match="unknown parameter"):
        run("study", clips, tmp_path, params={"evry": 3}, serial=True)
    with pytest.raises(HumocapError, match="to: expected one of"):
        run("export", clips, tmp_path, params={"to": "fbx"}, serial=True)
    with pytest.raises(FileNotFoundError):
        run("study", [tmp_path / "missing.bvh"], tmp_path, serial=True)
    assert stem("a/walk.humocap.json") == "walk" and stem("b/take.BVH") == "take"


# ----------------------------------------------------------------------------- on Dask
def test_two_worker_processes_give_the_serial_results_bit_for_bit(clients_results):
    serial, parallel, result = clients_results
    assert result.workers == 2 and result.done == len(serial)
    assert parallel == serial


def _split_parts(path: str, params: dict) -> list:
    """The study's parts of a clip, split per rate and comparison whatever its size."""
    from humocap.study import clip_parts
    everys = tuple(sorted(set(params["everys"]) | {params["every"]}))
    advice = tuple((b, m) for b in params["bounds"] for m in params["methods"])
    return clip_parts(path, everys, tuple(params["methods"]), params["resample_fps"], advice,
                      not params["keep_glitches"], split=True)


def test_clips_split_into_parts_on_two_workers_give_the_serial_results(client, clips, serial, tmp_path):
    job = dataclasses.replace(JOBS["study"], name="study-split", parts=_split_parts)
    result = run(job, clips[1:3], tmp_path, client, params=PARAMS, progress=False)
    assert result.ok and result.done == 2
    by_clip = {n.split(".")[0]: b for n, b in serial.items()}
    for i in result.items:
        assert (tmp_path / i.output).read_bytes() == by_clip[Path(i.input).stem]


@pytest.fixture(scope="module")
def clients_results(client, clips, serial, tmp_path_factory):
    out = tmp_path_factory.mktemp("dask")
    result = run("study", clips, out, client, params=PARAMS, progress=False)
    return serial, results_of(out), result


def test_a_worker_killed_mid_batch_loses_nothing_and_does_nothing_twice(client, clips, serial, tmp_path):
    killed = []

    def kill_a_busy_worker(item):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        if busy:
            pid = worker_pids(client)[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    result = run("study", clips, tmp_path, client, params=PARAMS, progress=False, on_done=kill_a_busy_worker)
    assert killed, "no worker was busy after the first clip: nothing was killed"
    assert result.ok and result.done == len(clips)
    assert results_of(tmp_path) == serial                     # every result, each once, as serial
    assert not [p for p in tmp_path.iterdir() if TEMP_MARK in p.name]
    manifest = json.loads(result.manifest.read_text())
    assert sorted(i["input"] for i in manifest["items"]) == sorted(map(str, clips))
    deadline = time.monotonic() + 60                          # the nanny starts a new worker
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert killed[0] not in worker_pids(client).values()


def test_an_input_that_raises_fails_alone_and_is_reported(clips, tmp_path, client):
    bad = tmp_path / "in" / "broken.bvh"
    bad.parent.mkdir()
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 zero 0\n")
    result = run("study", [clips[0], bad, clips[1]], tmp_path / "out", client, params=PARAMS, progress=False)
    assert [i.status for i in result.items] == ["done", "failed", "done"]
    assert result.failed[0].input == str(bad) and "broken.bvh" in result.failed[0].error
    assert f"FAILED {bad}:" in result.summary()
    manifest = json.loads(result.manifest.read_text())
    assert manifest["counts"] == {"done": 2, "skipped": 0, "failed": 1}


def _poisoned_parts(path: str, params: dict) -> list:
    """The study's parts, but the input named poison kills the worker that runs it."""
    if Path(path).stem == "poison":
        return [(os._exit, (3,))]
    return JOBS["study"].parts(path, params)


def test_an_input_that_keeps_killing_workers_fails_alone(client, clips, serial, tmp_path):
    poison = tmp_path / "in" / "poison.bvh"
    poison.parent.mkdir()
    poison.write_bytes(clips[0].read_bytes() + b"\n")
    job = dataclasses.replace(JOBS["study"], name="study-poisoned", parts=_poisoned_parts)
    result = run(job, [clips[0], poison, clips[1]], tmp_path / "out", client, params=PARAMS, progress=False)
    status = {Path(i.input).stem: i.status for i in result.items}
    assert status == {clips[0].stem: "done", "poison": "failed", clips[1].stem: "done"}
    assert "killed the worker" in result.failed[0].error


def test_a_rerun_after_a_crash_of_the_whole_batch_redoes_only_what_is_missing(clips, serial, tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "humocap.cli", "batch", "study", *map(str, clips), "--out", str(out),
           "--serial", "--everys", "6,12", "--methods", "slerp,nlerp", "--bounds", "5"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(results_of(out) if out.exists() else {}) < 2 and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        proc.kill()                                          # SIGKILL: the whole batch crashes
        proc.wait()
    before = results_of(out)
    assert 2 <= len(before) < len(clips), f"{len(before)} of {len(clips)} done when the batch was killed"
    assert not (out / "study.manifest.json").exists()
    result = run("study", clips, out, params=PARAMS, serial=True, progress=False)
    assert result.skipped == len(before) and result.done == len(clips) - len(before)
    assert {i.output for i in result.items if i.status == "skipped"} == set(before)
    assert results_of(out) == serial
    again = run("study", clips, out, params=PARAMS, serial=True, progress=False)
    assert again.done == 0 and again.skipped == len(clips)
    forced = run("study", clips[:1], out, params=PARAMS, serial=True, force=True, progress=False)
    assert forced.done == 1


# ----------------------------------------------------------------------------- the command
def test_the_command_exits_1_when_an_input_failed_and_says_which(clips, tmp_path, capsys):
    bad = tmp_path / "broken.bvh"
    bad.write_text("not a BVH\n")
    argv = ["batch", "study", str(clips[0]), str(bad), "--out", str(tmp_path / "out"), "--serial",
            "--everys", "6", "--methods", "slerp", "--bounds", ""]
    assert cli_main(argv) == 1
    printed = capsys.readouterr().out
    assert "| 1 | 0 | 1 |" in printed and f"FAILED {bad}" in printed
    assert cli_main(argv) == 1                                # the failure is tried again, the rest skipped
    assert "| 0 | 1 | 1 |" in capsys.readouterr().out
    assert cli_main(["batch", "study", str(tmp_path / "nothing.bvh"), "--out", str(tmp_path)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_export_draws_an_overlay_video_over_the_key_files_video(tmp_path):
    """``--to mp4``: what ``humocap render KEYS VIDEO`` writes, the video found in the key file;
    the video's content is part of the result's name."""
    import numpy as np

    from humocap import KeyframeSet, Pose, Skeleton
    from humocap.video import write_video
    write_video(tmp_path / "clip.mp4", [np.full((90, 160, 3), 30 + 5 * i, np.uint8) for i in range(12)], fps=12)
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, 12, 12, video={"path": "clip.mp4"})
    keys.set(0, Pose.rest(sk))
    keys.set(11, Pose.rest(sk).with_joint(sk, "l_elbow", [-90, 0, 0], degrees=True))
    keys.save(tmp_path / "k.humocap.json")
    result = run("export", [tmp_path / "k.humocap.json"], tmp_path / "out", params={"to": "mp4"},
                 serial=True, progress=False)
    assert result.ok, result.summary()
    direct = tmp_path / "direct.mp4"
    assert cli_main(["render", str(tmp_path / "k.humocap.json"), str(tmp_path / "clip.mp4"), "--to", str(direct)]) == 0
    assert (tmp_path / "out" / result.items[0].output).read_bytes() == direct.read_bytes()
    write_video(tmp_path / "clip.mp4", [np.full((90, 160, 3), 90, np.uint8)] * 12, fps=12)   # another video
    other = run("export", [tmp_path / "k.humocap.json"], tmp_path / "out", params={"to": "mp4"},
                serial=True, progress=False)
    assert other.done == 1 and other.items[0].output != result.items[0].output


def test_units_of_no_part_one_part_and_several_run_on_dask_and_come_back_in_their_order(client):
    # sizes make the engine hand them out in another order (largest parts first)
    units = [Unit("none", (), (len, ()), size=1),                            # len([]): no part
             Unit("three", tuple((abs, (x,)) for x in (-2, 3, -4)), (sorted, ()), size=900),
             Unit("one", ((abs, (-7,)),), (sum, ()), size=50)]
    outcomes = execute(units, client)
    assert [o.unit.name for o in outcomes] == ["none", "three", "one"]
    assert [o.value for o in outcomes] == [0, [2, 3, 4], 7]


def test_a_job_of_whole_tasks_on_two_workers_gives_the_serial_bytes(client, clips, tmp_path):
    serial = run("suggest", clips[:3], tmp_path / "serial", params={"max_error": 4.0}, serial=True,
                 progress=False)
    parallel = run("suggest", clips[:3], tmp_path / "dask", client, params={"max_error": 4.0}, progress=False)
    assert serial.done == parallel.done == 3 and parallel.workers == 2
    for a, b in zip(serial.items, parallel.items, strict=True):
        assert (tmp_path / "dask" / b.output).read_bytes() == (tmp_path / "serial" / a.output).read_bytes()


def test_one_task_runs_in_this_process_unless_a_cluster_is_asked_for(clips, tmp_path, monkeypatch):
    import humocap.batch.engine as engine

    def no_cluster(*a, **k):
        raise AssertionError("a LocalCluster was started for one task")

    monkeypatch.setattr(engine, "local_client", no_cluster)
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    result = run("study", clips[:1], tmp_path, params=PARAMS, progress=False)
    assert result.ok and result.done == 1 and result.workers == 0          # 0: in this process
    assert run("study", clips[:1], tmp_path, params=PARAMS, progress=False).skipped == 1
    with pytest.raises(AssertionError, match="LocalCluster was started"):
        run("study", clips[:1], tmp_path, params=PARAMS, workers=1, force=True, progress=False)
    with pytest.raises(AssertionError, match="LocalCluster was started"):
        run("study", clips[:2], tmp_path, params=PARAMS, force=True, progress=False)


def test_local_workers_import_the_preloads_and_lack_dasks_malloc_trim_setting():
    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        pytest.skip("this process's environment sets MALLOC_TRIM_THRESHOLD_ (its workers inherit it)")
    c = local_client(1, preload=("json.tool",))
    try:
        seen = c.run(lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"), "json.tool" in sys.modules))
    finally:
        cluster = c.cluster
        c.close()
        cluster.close()
    assert list(seen.values()) == [(None, True)]
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ                     # the nanny wrote none here


def test_a_file_format_error_crosses_a_process_whole():
    # a worker's error is pickled back to the client by Dask: it must arrive with its fields
    import pickle

    from humocap.errors import FileFormatError
    err = FileFormatError("clip.bvh", "expected a number", line=7, field="MOTION")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is FileFormatError
    assert (back.path, back.reason, back.line, back.field) == ("clip.bvh", "expected a number", 7, "MOTION")
    assert str(back) == str(err) == "clip.bvh, line 7, field 'MOTION': expected a number"


def test_the_local_cluster_refuses_a_client_without_its_keys(client):
    # the scheduler runs whatever it is sent: only this process (and its workers) may talk to it
    import socket
    import ssl

    from distributed import Client

    address = client.scheduler.address
    assert address.startswith("tls://127.0.0.1:"), address
    with pytest.raises((OSError, TimeoutError)):
        Client(address.replace("tls://", "tcp://"), timeout=3)     # plain TCP: no answer
    host, port = address.removeprefix("tls://").rsplit(":", 1)
    ctx = ssl.create_default_context()
    ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE     # TLS, but no client certificate
    with socket.create_connection((host, int(port)), timeout=5) as raw:
        with pytest.raises((ssl.SSLError, ConnectionError)):
            with ctx.wrap_socket(raw) as tls:
                tls.sendall(b"\0" * 8)
                if tls.recv(1) == b"":
                    raise ConnectionError("closed by the scheduler")


@pytest.fixture(scope="module")
def street_clip(tmp_path_factory) -> Path:
    """The first 12 frames of the shared street clip, as a video of its own (MJPEG, 25 fps)."""
    from humocap.video import VideoSource, write_video
    path = tmp_path_factory.mktemp("street") / "street.avi"
    with VideoSource(ROOT.parent / "shared" / "data" / "video" / "openpose_examples_media_video.avi") as v:
        frames = [v[i] for i in range(12)]
        fps = v.fps
    write_video(path, frames, fps, codec="mjpeg")
    return path


def test_detect_and_check_store_what_the_detector_and_the_check_give(street_clip, tmp_path):
    import numpy as np

    from humocap import KeyframeSet, Pose, Skeleton
    from humocap.camera import Camera
    from humocap.detect import check_against_video, load_detections, track_video
    from humocap.video import VideoSource

    out = tmp_path / "out"
    done = run("detect", [street_clip], out, serial=True, progress=False)
    assert done.ok and done.done == 1
    stored = load_detections(out / done.items[0].output)
    with VideoSource(street_clip) as video:
        direct = track_video(video, fps=video.fps)
        sk = Skeleton.humanoid()
        keys = KeyframeSet(sk, video.fps, len(video), camera=Camera.default(*video.size).to_dict(),
                           video={"path": street_clip.name, "fingerprint": video.fingerprint})
        keys.set(0, Pose.rest(sk))
        keys.set(11, Pose.rest(sk))
        expected = check_against_video(keys, video)
    assert stored.found.all() and np.array_equal(stored.landmarks, direct.landmarks)
    assert np.array_equal(stored.visibility, direct.visibility)

    key_file = street_clip.with_name("street.humocap.json")
    keys.save(key_file)
    checked = run("check", [key_file], out, serial=True, progress=False)
    assert checked.ok and checked.done == 1
    doc = json.loads((out / checked.items[0].output).read_text())
    assert doc["frames"] == list(range(12)) and doc["key_frames"] == [0, 11]
    assert doc["median_px"] == pytest.approx(expected.median_error())
    assert doc["flags"] == [f.to_dict() for f in expected.flags]
    # the check's result is named by the key file AND its video: a changed video is not
    # skipped but checked again, and here refused (it is not the video the keys were posed on)
    assert run("check", [key_file], out, serial=True, progress=False).skipped == 1
    street_clip.write_bytes(street_clip.read_bytes() + b"\0")
    again = run("check", [key_file], out, serial=True, progress=False)
    assert again.skipped == 0 and len(again.failed) == 1
    assert "fingerprint" in again.failed[0].error and "street.humocap.json" in again.failed[0].input
