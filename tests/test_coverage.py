"""human.coverage and `hri-env coverage`: the body beyond the tracked keypoints' spheres."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from hri_env.cell import DEFAULT_CELL_PATH, load_cell
from hri_env.cli import main
from hri_env.human.anthropometry import Anthropometry
from hri_env.human.body import PART_NAMES, BodyModel
from hri_env.human.coverage import (
    REFERENCE_POSES,
    body_coverage,
    uncovered_extents,
    untracked_parts,
    untracked_regions,
)
from hri_env.human.skeleton import Pose, synthesize_skeleton
from hri_env.keypoints import COCO18, HUMAN_KEYPOINT_COCO_INDEX, HUMAN_KEYPOINTS

CELL = load_cell()
BODY = BodyModel(1.75)
A = Anthropometry(1.75)
TRUNK_M = A.trunk_m
"""Neck keypoint to hip midpoint, upright: the chest ends 55 %, the abdomen 85 % down."""
POSES = dict(REFERENCE_POSES)


def coverage(keypoints=HUMAN_KEYPOINTS, radii=None, poses=REFERENCE_POSES, samples=2000):
    radii = CELL.human.radii_m if radii is None else radii
    parts, regions = body_coverage(BODY, keypoints, radii, poses, samples)
    return {p.part: p for p in parts}, {r.region: r for r in regions}


def test_the_untracked_parts_are_those_built_from_hips_knees_and_ankles() -> None:
    assert untracked_parts(BODY, HUMAN_KEYPOINTS) == (
        "pelvis",
        "r_thigh",
        "r_lower_leg",
        "l_thigh",
        "l_lower_leg",
    )
    assert untracked_regions(BODY, HUMAN_KEYPOINTS) == ("pelvis", "thigh", "lower_leg")
    assert untracked_parts(BODY, COCO18) == ()
    assert untracked_parts(BODY, ()) == PART_NAMES
    with pytest.raises(ValueError, match="unknown keypoints"):
        untracked_parts(BODY, ("r_toe",))


def test_chest_against_the_neck_sphere_alone_matches_the_hand_calculation() -> None:
    """Upright trunk, one sphere (0.25 m) at the neck keypoint, on the trunk axis.

    The chest's farthest own-surface point is the bottom pole of its lower end cap,
    0.55 t + r_c below the neck. Outside the abdomen (radius r_a < r_c), the cap's
    points at polar angle theta below the equator lie at sqrt(D^2 + 2 D r_c sin theta
    + r_c^2) from the neck (D = 0.55 t), largest at cos theta = r_a / r_c.
    """
    parts, _ = coverage(("neck",), [0.25], (("standing", Pose()),), samples=8000)
    chest = parts["chest"]
    r_c, r_a = A.radius_m("chest"), A.radius_m("abdomen")
    own = 0.55 * TRUNK_M + r_c - 0.25
    d = 0.55 * TRUNK_M
    sin_theta = math.sqrt(1.0 - (r_a / r_c) ** 2)
    exposed = math.sqrt(d * d + 2.0 * d * r_c * sin_theta + r_c * r_c) - 0.25
    assert chest.uncovered_m == pytest.approx(own, abs=1e-4)
    assert chest.exposed_uncovered_m == pytest.approx(exposed, abs=4e-3)
    assert chest.uncovered_m <= own + 1e-9 and chest.exposed_uncovered_m <= exposed + 1e-9
    assert chest.nearest == ("neck",) and chest.tracked and chest.touched


def test_arms_stretched_forward_leave_the_trunk_to_the_neck_sphere() -> None:
    """With both arms horizontal, only the neck sphere is near the trunk's lower ends,
    and the fingertip (a hand length beyond the wrist) is the hand's farthest point."""
    poses = (("reach_forward", POSES["reach_forward"]),)
    parts, regions = coverage(poses=poses)
    neck_radius = CELL.human.radius_m("neck")
    assert parts["chest"].uncovered_m == pytest.approx(
        0.55 * TRUNK_M + A.radius_m("chest") - neck_radius, abs=1e-4
    )
    assert parts["abdomen"].uncovered_m == pytest.approx(
        0.85 * TRUNK_M + A.radius_m("abdomen") - neck_radius, abs=1e-4
    )
    assert parts["abdomen"].nearest[0] == "neck"
    hand = A.hand_m - CELL.human.radius_m("r_wrist")
    assert parts["r_hand"].uncovered_m == pytest.approx(hand, abs=1e-4)
    assert parts["r_hand"].nearest[0] == "r_wrist"
    assert regions["hand"].uncovered_m == pytest.approx(hand, abs=1e-4)


def test_larger_radii_shrink_every_extent_by_exactly_the_growth() -> None:
    """Every sphere 5 cm larger: each sampled gap drops by 5 cm, so each extent too."""
    poses = REFERENCE_POSES[:2]
    parts, _ = coverage(poses=poses, samples=500)
    grown, _ = coverage(radii=CELL.human.radii_m + 0.05, poses=poses, samples=500)
    for name in PART_NAMES:
        for pose, value in parts[name].uncovered_by_pose_m.items():
            expected = max(value - 0.05, 0.0) if value > 0.0 else 0.0
            assert grown[name].uncovered_by_pose_m[pose] == pytest.approx(expected, abs=1e-12)


def test_more_spheres_never_uncover_more() -> None:
    poses = (("standing", Pose()),)
    neck_only, _ = coverage(("neck",), [0.25], poses, samples=500)
    all_twelve, _ = coverage(poses=poses, samples=500)
    for name in PART_NAMES:
        assert all_twelve[name].uncovered_m <= neck_only[name].uncovered_m + 1e-12


def test_the_worst_is_the_largest_over_the_poses() -> None:
    parts, regions = coverage(samples=500)
    for part in parts.values():
        assert part.uncovered_m == max(part.uncovered_by_pose_m.values())
        assert part.uncovered_by_pose_m[part.pose] == part.uncovered_m
        assert part.exposed_uncovered_m <= part.uncovered_m + 1e-12
    thigh = regions["thigh"]
    assert not thigh.tracked
    assert thigh.uncovered_m == max(parts["r_thigh"].uncovered_m, parts["l_thigh"].uncovered_m)
    # The arms hang along the thighs when standing: a wrist sphere reaches them, but no
    # sphere ever reaches the lower legs.
    assert thigh.touched and not regions["lower_leg"].touched


def test_absent_parts_give_nan_and_bad_input_is_refused() -> None:
    keypoints = synthesize_skeleton(Pose(), A)
    keypoints[COCO18.index("l_wrist")] = np.nan
    centres = keypoints[list(HUMAN_KEYPOINT_COCO_INDEX)]
    finite = np.isfinite(centres).all(axis=1)
    largest, _, _, at_worst = uncovered_extents(
        BODY.capsules(keypoints), centres[finite], CELL.human.radii_m[finite], 200
    )
    absent = [PART_NAMES.index(n) for n in ("l_forearm", "l_hand")]
    assert np.isnan(largest[absent]).all() and np.isnan(at_worst[absent]).all()
    assert np.isfinite(largest[PART_NAMES.index("r_hand")])
    with pytest.raises(ValueError, match="one finite radius"):
        body_coverage(BODY, HUMAN_KEYPOINTS, [0.1, 0.2])
    with pytest.raises(ValueError, match="uniquely named"):
        body_coverage(BODY, HUMAN_KEYPOINTS, CELL.human.radii_m, poses=())


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert main(["coverage", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_command_json(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys)
    assert data["untracked_regions"] == ["pelvis", "thigh", "lower_leg"]
    assert data["height_m"] == 1.75
    assert data["keypoint_radius_m"]["neck"] == 0.25
    assert data["poses"] == [name for name, _ in REFERENCE_POSES]
    hand = data["regions"]["hand"]
    assert hand["uncovered_m"] == pytest.approx(A.hand_m - 0.15, abs=1e-4)
    assert hand["nearest"][0] in ("r_wrist", "l_wrist") and hand["tracked"]
    assert data["regions"]["pelvis"]["tracked"] is False
    assert data["parts"]["l_thigh"]["region"] == "thigh"
    chest = data["regions"]["chest"]
    assert chest["uncovered_m"] >= chest["standing_uncovered_m"] > 0.0


def test_command_uses_the_cell_radii_and_the_height(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    text = DEFAULT_CELL_PATH.read_text()
    for side in ("r", "l"):
        text = text.replace(f"{side}_wrist = 0.15", f"{side}_wrist = 0.25")
    cell = tmp_path / "wide_wrists.toml"
    cell.write_text(text)
    data = run_json(capsys, "--cell", str(cell))
    assert data["regions"]["hand"]["uncovered_m"] == 0.0
    tall = run_json(capsys, "--height", "1.95")
    assert tall["regions"]["hand"]["uncovered_m"] == pytest.approx(
        Anthropometry(1.95).hand_m - 0.15, abs=1e-4
    )


def test_command_table_marks_the_untracked_regions(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["coverage"]) == 0
    out = capsys.readouterr().out
    marked = [line.split()[0] for line in out.splitlines() if line.endswith("UNTRACKED")]
    assert marked == ["pelvis", "thigh", "lower_leg"]


def test_command_rejects_a_bad_height(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["coverage", "--height", "3"]) == 2
    assert "height_m must be within" in capsys.readouterr().err
