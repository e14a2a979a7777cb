"""The editor's detector panel (humocap.widgets.propose), driven in-process on the shared street
clip with the real detector: Propose, Propose all keys with Cancel, the check's go-to list and
"Add key here", one undo step per key, the install command when the models are missing."""

from __future__ import annotations

import numpy as np
import pytest
from projection import projected  # tests/ is on sys.path

from humocap.detect import INSTALL_COMMAND, ModelError, detections_path


@pytest.fixture
def ed(street_editor):
    return street_editor


def test_propose_keys_the_frame_on_the_person_with_editable_targets_and_confidence(ed):
    assert not detections_path(ed.keys_path).exists()
    shown = []
    original = ed.image.show_points

    def show_points(names, uv, *, confidence=None, **kwargs):   # a canvas that draws confidence
        shown.append(confidence)
        return original(names, uv, **kwargs)
    ed.image.show_points = show_points
    ed.buttons["propose"].click()                     # what the browser does
    ed.wait()
    assert ed.detect_error is None, ed.notice
    s = ed.session
    assert 0 in s.keys and s.frame == 0
    targets = s.targets
    assert len(targets) >= 12 and all(t.pinned for t in targets.values())
    at = projected(ed, s.pose)
    error = [np.hypot(*(at[p] - np.array(t.uv))) for p, t in targets.items()]
    assert np.median(error) < 10.0                    # the model stands on the landmarks
    conf = ed._handles.confidence
    assert set(targets) <= set(conf) and all(0.0 <= c <= 1.0 for c in conf.values())
    assert min(conf[p] for p in targets) >= 0.5
    assert "detector confidence" in ed.status.value
    assert shown[-1] == conf                          # handed to the canvas, per handle
    # the handles stay editable: a drag of one refits against the others, one more undo step
    u, v = targets["l_wrist"].uv
    s.drag("l_wrist", (u + 20.0, v), final=True)
    assert s.targets["l_wrist"].uv == (u + 20.0, v) and len(s.targets) == len(targets)
    s.undo()
    assert s.targets["l_wrist"].uv == (u, v)
    s.undo()                                          # the proposal was one step
    assert 0 not in s.keys and not s.can_undo


def test_missing_models_show_the_install_command_not_a_traceback(ed, tmp_path):
    ed.detect_models = tmp_path / "no-models"
    ed.buttons["propose"].click()
    ed.wait()
    assert isinstance(ed.detect_error, ModelError)
    assert INSTALL_COMMAND in ed.notice and "Traceback" not in ed.status.value
    assert INSTALL_COMMAND in ed.status.value
    assert 0 not in ed.session.keys
    assert not ed.buttons["propose"].disabled        # ready for the next try
    with pytest.raises(ModelError, match=INSTALL_COMMAND):
        ed.propose(wait=True)


def key_two_frames(ed, a: int, b: int) -> None:
    """Keys at ``a`` and ``b`` that are both the rest pose placed as the editor starts."""
    s = ed.session
    s.go_to(a)
    s.set_key()
    s.go_to(b)
    s.copy_previous_key()


def test_propose_all_keys_poses_every_key_one_undo_step_each_and_keeps_the_detections(ed):
    key_two_frames(ed, 0, 8)
    ed.session.go_to(4)
    ed.propose_all_keys(wait=True)
    s = ed.session
    assert s.frame == 4 and list(s.keys.frames) == [0, 8]
    assert detections_path(ed.keys_path).exists()
    for f in (0, 8):
        t = s.keys.targets(f)
        assert len(t) >= 12
        at = projected(ed, s.keys[f])
        assert np.median([np.hypot(*(at[p] - np.array(x.uv))) for p, x in t.items()]) < 10.0
        assert f in ed.confidence
    s.undo()                                          # one undo step per key
    assert s.keys.targets(8) == {} and len(s.keys.targets(0)) >= 12
    s.undo()
    assert s.keys.targets(0) == {} and list(s.keys.frames) == [0, 8]
    s.undo()                                          # then the copy that made the key at 8
    assert list(s.keys.frames) == [0]


def test_cancel_stops_propose_all_keys_and_changes_nothing(ed):
    key_two_frames(ed, 0, 40)
    before = {f: ed.session.keys[f].rotations.copy() for f in (0, 40)}
    seen = []

    def on_bar(change):                               # the user presses Cancel as the bar moves
        seen.append(change["new"])
        if change["new"] >= 3:
            ed.buttons["cancel_detect"].click()
    ed.detect_progress.observe(on_bar, "value")
    ed.propose_all_keys(wait=True)
    assert "cancelled" in ed.notice and ed.detect_error is None
    assert max(seen) < 41                             # stopped long before the 41 frames
    assert not detections_path(ed.keys_path).exists()
    for f in (0, 40):
        np.testing.assert_array_equal(ed.session.keys[f].rotations, before[f])
        assert ed.session.keys.targets(f) == {}


def test_the_check_lists_where_to_key_and_add_key_here_keys_it(ed):
    ed.propose(wait=True)                             # frame 0 on the person
    s = ed.session
    s.go_to(24)
    s.copy_previous_key()                             # frame 24 held at frame 0's pose: the walk leaves it
    ed.check_in_betweens(wait=True)
    flags = ed.check.flags
    assert flags and ed.flag_list.layout.display != "none"
    assert [label for label, _ in ed.flag_list.options] == [f.message for f in flags]
    pick = next(n for n, f in enumerate(flags) if f.kind == "add_key")
    ed.flag_list.value = pick                         # clicking an entry goes to its frame
    frame = flags[pick].frame
    assert s.frame == frame and 0 < frame < 24 and frame not in s.keys
    ed.buttons["add_key_here"].click()
    ed.wait()
    assert ed.detect_error is None, ed.notice
    assert frame in s.keys and len(s.keys.targets(frame)) >= 12
    point = flags[pick].point
    at = projected(ed, s.keys[frame])
    assert np.hypot(*(at[point] - np.array(s.keys.targets(frame)[point].uv))) < flags[pick].error_px
