"""Notebook 03 runs the key-frame study on every real clip headless; the numbers it prints
carry the study's findings, and docs/keyframe_study.md holds the same numbers."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from test_notebooks import run_notebook

DOC = Path(__file__).resolve().parents[1] / "docs" / "keyframe_study.md"
NUM = r"([\d.]+)"
CLIPS = {"ad_cartwheel_clean", "ad_cmu1_jumping_jacks_30fps", "ad_fair1_dab_30fps",
         "cmu_01_01_original_cgspeed", "cmu_131_01_walk", "cmu_131_03_hop"}
AT_120 = {"ad_cartwheel_clean", "cmu_01_01_original_cgspeed", "cmu_131_01_walk", "cmu_131_03_hop"}
AT_30 = {"ad_cmu1_jumping_jacks_30fps", "ad_fair1_dab_30fps"} | {f"{c}@30fps" for c in AT_120}


@pytest.fixture(scope="module")
def out() -> str:
    return run_notebook("03_keyframe_study.ipynb")


@pytest.fixture(scope="module")
def n18(out) -> dict[tuple[str, str], dict[str, float]]:
    """(clip, method) → the N = 18 numbers the notebook printed."""
    rows = re.findall(rf"N=18 (\S+) (\w+): mean {NUM} deg, worst {NUM} deg, p99 {NUM} deg, "
                      rf"worst position {NUM} mm, rms acc {NUM} deg/s2", out)
    return {(c, m): {"mean": float(a), "worst": float(w), "p99": float(p), "pos": float(x), "acc": float(r)}
            for c, m, a, w, p, x, r in rows}


def test_every_clip_is_studied_at_its_own_rate_and_120_fps_ones_at_30_too(out, n18):
    assert {c for c, _ in n18} == AT_120 | AT_30
    assert {m for _, m in n18} == {"euler", "axis_angle", "nlerp", "slerp", "spline"}
    assert len(n18) == 50
    assert "study: 10 clip studies in" in out


def test_the_study_fits_in_the_time_budget(out):
    wall, cpu, workers = re.search(rf"study: 10 clip studies in {NUM} s \({NUM} s of CPU time on "
                                   r"(\d+) workers\)", out).groups()
    # under 2 minutes on a 2-core machine: the CPU time is what the machine's load does not
    # change (wall time ≈ CPU time / 2 when nothing else runs)
    assert float(cpu) < 60.0, f"study CPU time {cpu} s"
    assert int(workers) == 2
    print(f"key-frame study: {wall} s wall, {cpu} s CPU")


def test_one_key_every_18_frames_is_far_from_enough_at_30_fps(n18, out):
    for clip in AT_30:
        assert n18[clip, "slerp"]["mean"] > 4.0, clip
        assert n18[clip, "slerp"]["worst"] > 50.0, clip
    for clip in AT_120:
        assert n18[clip, "slerp"]["mean"] < 2.5, clip
        # the same N at 30 fps is 4 times as long between keys: several times the error
        assert n18[f"{clip}@30fps", "slerp"]["mean"] > 2.5 * n18[clip, "slerp"]["mean"]
    ratios = [float(r) for r in re.findall(r"120 vs 30 fps, \S+: slerp mean [\d.]+ -> [\d.]+ deg \(([\d.]+)x\)", out)]
    assert len(ratios) == 4 and min(ratios) > 2.5


def test_slerp_and_nlerp_are_indistinguishable_on_real_motion(n18):
    for clip in AT_120 | AT_30:
        s, q = n18[clip, "slerp"], n18[clip, "nlerp"]
        assert abs(s["mean"] - q["mean"]) < 0.05, clip
        assert abs(s["worst"] - q["worst"]) < 1.0, clip
    # and neither is better everywhere: slerp's worst error is not always the lower one
    assert any(n18[c, "slerp"]["worst"] > n18[c, "nlerp"]["worst"] for c in AT_120 | AT_30)
    assert any(n18[c, "slerp"]["worst"] < n18[c, "nlerp"]["worst"] for c in AT_120 | AT_30)


def test_euler_lerp_is_close_to_slerp_but_fails_badly_on_the_turning_hop(n18, out):
    for clip in AT_120 | AT_30:
        assert abs(n18[clip, "euler"]["mean"] - n18[clip, "slerp"]["mean"]) < 0.5, clip
    hop = "cmu_131_03_hop@30fps"
    assert n18[hop, "euler"]["worst"] > n18[hop, "slerp"]["worst"] + 40
    assert re.search(rf"worst N=18 {hop} euler: [\d.]+ deg at Hips", out)
    # ... and beats slerp's worst on the cartwheel, where the joint's path is no great circle
    cart = "ad_cartwheel_clean@30fps"
    assert n18[cart, "euler"]["worst"] < n18[cart, "slerp"]["worst"] - 10
    turn, path = map(float, re.search(rf"worst N=18 {cart} slerp: [\d.]+ deg at \w+ frame \d+; keys "
                                      rf"{NUM} deg apart, captured path {NUM} deg", out).groups())
    assert path > 1.5 * turn


def test_axis_angle_lerp_breaks_where_whole_body_turns_pass_180_degrees(n18):
    for clip in ("ad_cartwheel_clean", "ad_cartwheel_clean@30fps", "ad_fair1_dab_30fps",
                 "cmu_01_01_original_cgspeed", "cmu_131_03_hop"):
        assert n18[clip, "axis_angle"]["worst"] > 170.0, clip
        assert n18[clip, "slerp"]["worst"] < 130.0, clip


def test_the_spline_is_more_accurate_at_120_fps_and_always_smoother(n18):
    for clip in AT_120:
        assert n18[clip, "spline"]["mean"] < n18[clip, "slerp"]["mean"], clip
    for clip in AT_120 | AT_30:
        assert n18[clip, "spline"]["acc"] < 0.5 * n18[clip, "slerp"]["acc"], clip


def test_suggest_keys_needs_fewer_keys_than_uniform_spacing_for_the_same_bound(out):
    rows = re.findall(r"advice (\S+) (\w+) 5 deg: suggested (\d+) keys \(longest gap (\d+)\), "
                      rf"uniform (\d+) keys \(N=(\d+)\); uniform with (\d+) keys: worst {NUM} deg", out)
    assert len(rows) == 50
    for clip, method, k, _gap, u, _every, same, worst in rows:
        assert int(k) < int(u), (clip, method)
        assert int(same) <= int(k)
        if method == "slerp":
            assert float(worst) > 5.0, clip           # as many uniform keys break the bound
    dab = re.search(rf"dab: suggested (\d+) keys, worst {NUM} deg; every 18 frames: (\d+) keys, "
                    rf"worst {NUM} deg", out).groups()
    assert float(dab[1]) <= 5.0 and float(dab[3]) > 100.0


def test_the_conclusion_states_what_the_numbers_show(out):
    text = out.split("CONCLUSION\n", 1)[1]
    assert "does **not** suffice" in text
    assert "Slerp vs nlerp: no difference that matters" in text
    assert "not always in slerp's favour" in text
    assert "Axis-angle lerp is the one clear loser" in text


def test_the_committed_study_document_has_the_same_numbers(n18):
    """docs/keyframe_study.md is generated by `humocap study ../shared/data/bvh --out
    docs/keyframe_study.md`; rerun it when the numbers change."""
    text = DOC.read_text(encoding="utf-8")
    head = text.split("## At N = 18", 1)[1].split("\n## ", 1)[0]
    lines = [ln for ln in head.splitlines() if ln.startswith("| ") and not ln.startswith("| clip")
             and not ln.startswith("| ---")]
    methods = ["euler", "axis_angle", "nlerp", "slerp", "spline"]
    assert "| clip | fps | frames | keys | " + " | ".join(methods) + " |" in head
    seen = set()
    for ln in lines:
        cells = [c.strip().strip("*") for c in ln.strip("|").split("|")]
        clip = cells[0]
        seen.add(clip)
        for m, cell in zip(methods, cells[4:]):
            mean, worst = (float(x) for x in cell.split(" / "))
            assert mean == pytest.approx(n18[clip, m]["mean"], abs=0.006), (clip, m)
            assert worst == pytest.approx(n18[clip, m]["worst"], abs=0.06), (clip, m)
    assert seen == AT_120 | AT_30
    for credit in ("CMU Graphics Lab Motion Capture Database", "mocap.cs.cmu.edu", "MIT",
                   "AnimatedDrawings", "## Conclusion", "## Settings"):
        assert credit in text
