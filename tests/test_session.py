"""PoseSession: the editor's state machine — editing, auto-key, undo/redo, autosave."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from humocap import FileFormatError, HumocapError, KeyframeSet, Skeleton
from humocap.rotations import quat_angle
from humocap.session import PoseSession


@pytest.fixture
def session(tmp_path):
    sk = Skeleton.humanoid()
    s = PoseSession(KeyframeSet(sk, fps=25, n_frames=100), tmp_path / "s.humocap.json")
    yield s
    s.close()


def on_disk(session) -> KeyframeSet:
    session.flush()
    return KeyframeSet.load(session.path)


def test_edits_are_keys_and_reach_the_file(session):
    session.go_to(10)
    session.set_joint("l_elbow", [-90, 0, 0], degrees=True)
    assert session.is_key and session.keys.frames == [10]
    saved = on_disk(session)
    assert saved.frames == [10]
    np.testing.assert_allclose(np.degrees(saved[10].euler[session.skeleton.index("l_elbow")]), [-90, 0, 0])


def test_between_keys_the_pose_is_interpolated(session):
    session.go_to(0)
    session.set_joint("l_elbow", [0, 0, 0])
    session.go_to(20)
    session.set_joint("l_elbow", [-90, 0, 0], degrees=True)
    pose = session.go_to(10)
    assert not session.is_key
    elbow = session.skeleton.index("l_elbow")
    assert np.degrees(quat_angle(pose.rotations[elbow])) == pytest.approx(45)
    session.method = "nlerp"
    assert np.degrees(quat_angle(session.pose_at(5).rotations[elbow])) < 22.5


def test_a_slider_drag_is_one_undo_step(session):
    session.go_to(5)
    for a in range(0, -91, -10):
        session.set_joint("l_knee", [a, 0, 0], degrees=True)
    session.set_root_position([0.5, 0.9, 0])
    session.undo()                                   # the root move
    session.undo()                                   # the whole knee drag
    assert session.keys.frames == []
    session.redo()
    np.testing.assert_allclose(np.degrees(session.euler[session.skeleton.index("l_knee")]), [-90, 0, 0])
    assert on_disk(session).frames == [5]


def test_undo_returns_to_the_frame_of_the_change(session):
    session.go_to(30)
    session.set_joint("skullbase", [10, 0, 0], degrees=True)
    session.go_to(60)
    session.undo()
    assert session.frame == 30 and session.keys.frames == []
    with pytest.raises(HumocapError, match="nothing to undo"):
        session.undo()


def test_key_buttons(session):
    session.go_to(10)
    session.set_joint("l_hip", [-30, 0, 0], degrees=True)
    session.go_to(40)
    session.copy_previous_key()
    assert session.keys[40] == session.keys[10]
    session.delete_key()
    assert session.keys.frames == [10]
    with pytest.raises(HumocapError, match="no key at frame 40"):
        session.delete_key()
    session.go_to(10)
    session.reset_joint("l_hip")
    assert np.allclose(session.euler[session.skeleton.index("l_hip")], 0)
    with pytest.raises(HumocapError, match="no key before frame 10"):
        session.copy_previous_key()


def test_without_auto_key_edits_wait_for_set_key(session):
    session.auto_key = False
    session.go_to(12)
    session.set_joint("r_elbow", [-45, 0, 0], degrees=True)
    assert session.has_pending_edit and session.keys.frames == []
    session.set_key()
    assert not session.has_pending_edit and session.keys.frames == [12]
    session.go_to(20)
    session.set_joint("r_elbow", [-10, 0, 0], degrees=True)
    session.go_to(21)                                # moving on discards the pending edit
    assert session.keys.frames == [12]


def test_entered_angles_are_not_recomputed_while_editing(session):
    session.go_to(3)
    session.set_joint("l_shoulder", [0, 90, 0], degrees=True)      # gimbal lock of XYZ
    session.set_joint("l_shoulder", [30, 90, 20], degrees=True)
    np.testing.assert_allclose(np.degrees(session.euler[session.skeleton.index("l_shoulder")]), [30, 90, 20])


def test_edits_from_many_threads_are_all_saved(session):
    def worker(frame):
        session.go_to(frame)
        session.set_root_position([frame / 100, 0.9, 0])

    for f in range(0, 50, 5):                        # widget callbacks arrive on other threads
        t = threading.Thread(target=worker, args=(f,))
        t.start()
        t.join()
    assert on_disk(session).frames == list(range(0, 50, 5))


def test_a_failed_autosave_is_reported_and_retried(session, monkeypatch):
    from humocap.io import files
    calls = []

    def failing(path, text, **kwargs):
        calls.append(path)
        raise OSError("disk full")

    monkeypatch.setattr(files, "atomic_write_text", failing)
    session.set_joint("vl5", [5, 0, 0], degrees=True)
    with pytest.raises(OSError, match="disk full"):
        session.flush()
    assert isinstance(session.autosave_error, OSError)
    monkeypatch.undo()
    session.set_joint("vl5", [6, 0, 0], degrees=True)
    session.flush()
    assert session.autosave_error is None and on_disk(session).frames == [0]


def test_pending_changes_are_written_when_the_interpreter_exits(tmp_path):
    path = tmp_path / "exit.humocap.json"
    code = textwrap.dedent(f"""
        import humocap
        from humocap.session import PoseSession
        sk = humocap.Skeleton.humanoid()
        s = PoseSession(humocap.KeyframeSet(sk, fps=25, n_frames=300), {str(path)!r})
        for f in range(0, 300, 3):                # a burst of edits, then exit without close()
            s.go_to(f)
            s.set_joint("l_knee", [f / 10, 0, 0])
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    assert len(KeyframeSet.load(path)) == 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exit.humocap.json"]   # no temp or lock file


def test_a_burst_of_edits_is_written_once_it_pauses(session, monkeypatch):
    from humocap.io import files
    writes = []
    real = files.atomic_write_text
    monkeypatch.setattr(files, "atomic_write_text", lambda p, t, **kw: (writes.append(t), real(p, t, **kw))[1])
    session.go_to(4)
    for a in range(60):                               # a drag: 60 moves in a fraction of a second
        session.set_joint("l_elbow", [-a, 0, 0], degrees=True)
    session.flush()
    assert 1 <= len(writes) <= 3
    np.testing.assert_allclose(np.degrees(on_disk(session)[4].euler[session.skeleton.index("l_elbow")]),
                               [-59, 0, 0])


# ----------------------------------------------------------------------------- two editors
def two_sessions(tmp_path):
    sk = Skeleton.humanoid()
    path = tmp_path / "shared.humocap.json"
    KeyframeSet(sk, fps=25, n_frames=100).save(path)
    return PoseSession.open(path), PoseSession.open(path), path


def edit(session, frame, degrees):
    session.go_to(frame)
    session.set_joint("l_elbow", [degrees, 0, 0], degrees=True)


def test_a_second_editor_is_detected_not_overwritten(tmp_path):
    from humocap.session import WriteConflict
    a, b, path = two_sessions(tmp_path)
    try:
        edit(a, 10, -30)
        a.flush()
        edit(b, 20, -60)                               # b's autosave would drop a's key 10
        with pytest.raises(WriteConflict, match="changed by another editor") as info:
            b.flush()
        assert str(path) in str(info.value) and "NOT overwritten" in str(info.value)
        assert b.conflict is info.value and b.autosave_error is info.value
        assert KeyframeSet.load(path).frames == [10]   # a's file stands
        edit(b, 30, -10)                                # later edits do not overwrite it either
        with pytest.raises(WriteConflict):
            b.flush()
        assert KeyframeSet.load(path).frames == [10] and b.unsaved_changes == 2
    finally:
        a.close()
        with pytest.raises(WriteConflict):             # closing says so too
            b.close()


def test_merge_takes_the_keys_of_both_and_lists_the_conflicts(tmp_path):
    from humocap.session import WriteConflict
    a, b, path = two_sessions(tmp_path)
    elbow = a.skeleton.index("l_elbow")
    try:
        for f, deg in ((10, -30), (40, -40)):
            edit(a, f, deg)
        a.flush()
        for f, deg in ((20, -60), (40, -80)):
            edit(b, f, deg)
        with pytest.raises(WriteConflict):
            b.flush()
        preview = b.merge(apply=False)
        assert (preview.added, preview.conflicts, preview.applied) == ((10,), (40,), False)
        assert b.keys.frames == [20, 40] and b.conflict is not None      # a preview changes nothing
        done = b.merge(prefer="mine")
        assert done.taken_from_theirs == () and b.conflict is None
        b.flush()
        merged = KeyframeSet.load(path)
        assert merged.frames == [10, 20, 40]
        assert np.degrees(merged[40].euler[elbow, 0]) == pytest.approx(-80)   # mine kept
        assert np.degrees(merged[10].euler[elbow, 0]) == pytest.approx(-30)   # theirs added
        b.undo()                                        # the merge is one undo step
        assert b.keys.frames == [20, 40]
        b.redo()
        # a is now the one behind: it merges too, taking theirs on the conflict
        edit(a, 40, -45)
        with pytest.raises(WriteConflict):
            a.flush()
        assert a.merge(take_theirs=[40]).taken_from_theirs == (40,)
        a.flush()
        assert np.degrees(KeyframeSet.load(path)[40].euler[elbow, 0]) == pytest.approx(-80)
    finally:
        a.close()
        b.close()


def test_reload_and_save_as_resolve_a_conflict(tmp_path):
    from humocap.session import WriteConflict
    a, b, path = two_sessions(tmp_path)
    try:
        edit(a, 10, -30)
        a.flush()
        edit(b, 20, -60)
        with pytest.raises(WriteConflict):
            b.flush()
        other = tmp_path / "mine.humocap.json"
        b.save_as(other)
        assert b.path == other and b.conflict is None
        assert KeyframeSet.load(other).frames == [20] and KeyframeSet.load(path).frames == [10]
        edit(b, 25, -5)
        b.flush()                                        # autosave goes on in the new file
        assert KeyframeSet.load(other).frames == [20, 25] and KeyframeSet.load(path).frames == [10]
        with pytest.raises(HumocapError, match="exists"):
            b.save_as(path)
        # a falls behind, reloads: a's own edit comes back with undo
        b2 = PoseSession.open(other)
        edit(a, 60, -20)
        edit(b2, 70, -20)
        b2.flush()
        a.save_as(other, overwrite=True)                 # an explicit overwrite is allowed
        a.close()
        assert KeyframeSet.load(other).frames == [10, 60]
        with pytest.raises(WriteConflict):
            edit(b2, 71, -20)
            b2.flush()
        b2.reload()
        assert b2.keys.frames == [10, 60] and b2.conflict is None
        b2.undo()
        assert b2.keys.frames == [20, 25, 70, 71]
        b2.flush()
        assert KeyframeSet.load(other).frames == [20, 25, 70, 71]
        b2.close()
    finally:
        a.close()
        b.close()


EDITOR = textwrap.dedent("""
    import sys
    from humocap.session import PoseSession, WriteConflict
    s = PoseSession.open(sys.argv[1])
    print("opened", flush=True)
    sys.stdin.readline()                    # the other process writes meanwhile
    s.go_to(int(sys.argv[2]))
    s.set_joint("l_knee", [0.5, 0, 0])
    try:
        s.flush()
        print("saved", flush=True)
    except WriteConflict as exc:
        print("conflict", exc, flush=True)
        try:
            s.close()
        except WriteConflict:
            pass
""")


def test_two_processes_on_one_file_detect_each_other(tmp_path):
    path = tmp_path / "shared.humocap.json"
    KeyframeSet(Skeleton.humanoid(), fps=25, n_frames=100).save(path)
    procs = [subprocess.Popen([sys.executable, "-c", EDITOR, str(path), str(frame)], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE) for frame in (10, 20)]
    try:
        for p in procs:
            assert p.stdout.readline().strip() == "opened"
        outcomes = []
        for p in procs:                             # one after the other: the first writes
            p.stdin.write("\n")
            p.stdin.flush()
            outcomes.append(p.stdout.readline().strip())
            assert p.wait(timeout=60) == 0
    finally:
        for p in procs:
            p.kill()
    assert outcomes[0] == "saved"
    assert outcomes[1].startswith("conflict") and str(path) in outcomes[1]
    assert KeyframeSet.load(path).frames == [10]


def test_a_state_load_would_refuse_is_not_autosaved(session):
    session.go_to(90)
    session.set_joint("l_knee", [-20, 0, 0], degrees=True)
    session.flush()
    session.keys.notes = 5                            # not text: the file could not be loaded
    session.metadata_changed()
    with pytest.raises(FileFormatError, match="expected a string") as info:
        session.flush()
    assert info.value.field == "notes" and "not saved" in str(info.value)
    assert str(session.autosave_error) == str(info.value) and session.unsaved_changes == 1
    assert KeyframeSet.load(session.path).frames == [90]   # the last good file stays loadable
    session.keys.notes = "fixed"
    session.metadata_changed()
    session.flush()
    assert KeyframeSet.load(session.path).notes == "fixed" and session.unsaved_changes == 0


FAILING_SCRIPT = textwrap.dedent("""
    import os, humocap
    from humocap.session import PoseSession
    path = {path!r}
    s = PoseSession(humocap.KeyframeSet(humocap.Skeleton.humanoid(), fps=25, n_frames=300), path)
    s.set_joint("l_knee", [0.1, 0, 0])
    s.flush()
    os.chmod(path, 0o444)                       # from now on every autosave fails
    for f in range(1, 41):                      # 40 edits, then the script ends without close()
        s.go_to(f)
        s.set_joint("l_knee", [f / 10, 0, 0])
""")


def test_a_failed_autosave_is_reported_loudly_at_exit(tmp_path):
    path = tmp_path / "exit.humocap.json"
    run = subprocess.run([sys.executable, "-c", FAILING_SCRIPT.format(path=str(path))],
                         capture_output=True, text=True, timeout=120)
    err = run.stderr
    assert "AUTOSAVE FAILED" in err and "40 unsaved changes" in err and str(path) in err, err
    assert "read-only" in err
    rescued = [p for p in tmp_path.iterdir() if ".unsaved-" in p.name]
    assert len(rescued) == 1 and str(rescued[0]) in err
    assert len(KeyframeSet.load(rescued[0])) == 41
    assert len(KeyframeSet.load(path)) == 1          # the read-only file was left as it was


def test_a_camera_change_is_saved_and_undone_without_touching_the_keys(session):
    session.go_to(10)
    session.set_joint("l_elbow", [-30, 0, 0], degrees=True)
    motion = session.motion()
    version = session.version
    for focal in (900.0, 950.0, 1000.0):              # a drag of the focal-length slider
        session.set_camera({"focal_px": focal})
    assert session.motion() is motion and session.version == version   # the keys did not change
    assert on_disk(session).camera == {"focal_px": 1000.0}
    session.undo()                                   # the whole drag is one step
    assert session.keys.camera is None and on_disk(session).camera is None
    assert session.keys.frames == [10]


def test_a_key_can_be_moved(session):
    session.go_to(80)
    session.set_joint("l_hip", [-20, 0, 0], degrees=True)
    pose = session.keys[80]
    session.go_to(30)
    with pytest.raises(HumocapError, match="no key at frame 30"):
        session.move_key(40)
    session.go_to(80)
    session.move_key(40)
    assert session.frame == 40 and session.keys.frames == [40] and session.keys[40] == pose
    assert on_disk(session).frames == [40]
    session.undo()
    assert session.keys.frames == [80] and session.frame == 80


def test_keeping_mine_over_a_conflict_takes_an_explicit_overwrite(tmp_path):
    from humocap.session import WriteConflict
    a, b, path = two_sessions(tmp_path)
    try:
        edit(a, 10, -30)
        a.flush()
        edit(b, 20, -60)
        with pytest.raises(WriteConflict):
            b.flush()
        with pytest.raises(WriteConflict):
            b.save_as(path)                          # the same file, not forced: still refused
        assert KeyframeSet.load(path).frames == [10]
        b.save_as(path, overwrite=True)              # "keep mine"
        assert KeyframeSet.load(path).frames == [20] and b.conflict is None
    finally:
        b.close()
    edit(a, 30, -5)
    with pytest.raises(WriteConflict):               # now a is the one behind
        a.close()
