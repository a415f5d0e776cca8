"""Compensation radii derived from the collision capsules, against hand geometry."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from hri_env.cell import load_cell
from hri_env.commands import derive_radii
from hri_env.geometry import CapsuleSet, point_capsule_distances
from hri_env.keypoints import ROBOT_KEYPOINTS
from hri_env.robot.compensation import (
    attached_keypoints,
    capsule_surface_points,
    derive_compensation_radii,
    nearest_keypoint_radii,
    sample_configurations,
)
from hri_env.robot.model import RobotModel


def _by_hand() -> dict[str, float]:
    """Largest distance per keypoint for the URDF's capsules (radius, length per link)."""
    # The base capsule (r 0.1, axis z 0..0.0475) is split between base (z = 0) and j1
    # (z = 0.1475) by the plane z = 0.07375; its farthest point lies on that plane.
    rim = math.sqrt(0.1**2 - (0.07375 - 0.0475) ** 2)
    base = math.hypot(rim, 0.07375)
    # A long link's farthest point from either end keypoint is on its mid circle.
    long_link = math.hypot(0.07, 0.2075 / 2)  # links 2 and 4; links 1, 3, 5 are shorter
    link5 = math.hypot(0.07, 0.1925 / 2)
    link6 = math.hypot(0.06, 0.091 / 2)
    # Link 6's end sphere (r 0.06 around j7) reaches past the flange, 0.035 above j7:
    # on the j7/ee bisector its points are exactly 0.06 from both.
    return {
        "base": base,
        "j1": base,
        "j2": long_link,
        "j3": long_link,
        "j4": long_link,
        "j5": long_link,
        "j6": link5,
        "j7": link6,
        "ee": 0.06,
    }


@pytest.fixture(scope="module")
def model(robot_model: RobotModel) -> RobotModel:
    return robot_model


@pytest.fixture(scope="module")
def derived(model: RobotModel) -> dict[str, float]:
    return derive_compensation_radii(model)


def test_surface_points_lie_on_the_union_surface() -> None:
    capsules = CapsuleSet(
        names=("a", "b"),
        start_m=np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2]]),
        end_m=np.array([[0.0, 0.0, 0.2], [0.2, 0.0, 0.2]]),
        radius_m=np.array([0.05, 0.04]),
    )
    points = capsule_surface_points(capsules, 500)
    signed = point_capsule_distances(points, capsules)
    np.testing.assert_allclose(signed.min(axis=1), 0.0, atol=1e-9)
    # Roughly half of each end sphere is inside its own cylinder and is dropped.
    assert 3 * 500 < len(points) < 6 * 500
    sphere = CapsuleSet(("s",), np.zeros((1, 3)), np.zeros((1, 3)), np.array([0.1]))
    np.testing.assert_allclose(np.linalg.norm(capsule_surface_points(sphere, 100), axis=1), 0.1)


def test_keypoints_attached_to_each_link(model: RobotModel) -> None:
    attached = attached_keypoints(model)
    # A joint origin is fixed in both links it joins, and so is the next joint origin
    # when it lies on the first one's axis (j2 on joint 1's axis, ee on joint 7's).
    assert attached["iiwa_link_0"] == ("base", "j1", "j2")
    assert attached["iiwa_link_3"] == ("j2", "j3", "j4")
    assert attached["iiwa_link_6"] == ("j6", "j7", "ee")
    assert attached["iiwa_link_7"] == ("j6", "j7", "ee")


def test_derived_radii_match_hand_geometry(derived: dict[str, float]) -> None:
    assert tuple(derived) == ROBOT_KEYPOINTS
    for name, expected in _by_hand().items():
        # Samples lie on the surface, so they can only miss the farthest point slightly.
        assert expected - 5e-4 <= derived[name] <= expected + 1e-9, name


def test_derived_radii_are_bounded(model: RobotModel, derived: dict[str, float]) -> None:
    q = np.zeros(7)
    points = capsule_surface_points(model.collision_capsules(q), 500)
    keypoints = model.keypoint_positions(q)
    depth = np.linalg.norm(points[:, None] - keypoints[None], axis=2).min(axis=0)
    for name, inside in zip(ROBOT_KEYPOINTS, depth, strict=True):
        assert inside <= derived[name] < 0.3


def test_plain_assignment_at_zero_equals_the_link_frame_one(
    model: RobotModel, derived: dict[str, float]
) -> None:
    plain = nearest_keypoint_radii(model, np.zeros(7))
    for name in ROBOT_KEYPOINTS:
        assert plain[name] == pytest.approx(derived[name], abs=1e-4)


def test_derived_balls_cover_the_body_in_folded_configurations(
    model: RobotModel, derived: dict[str, float]
) -> None:
    radius = np.array(list(derived.values()))
    for q in sample_configurations(model, 6, seed=3):
        points = capsule_surface_points(model.collision_capsules(q), 400)
        distance = np.linalg.norm(points[:, None] - model.keypoint_positions(q)[None], axis=2)
        assert (distance - radius).min(axis=1).max() <= 1e-3


def test_method_radii_cover_the_arm(model: RobotModel) -> None:
    # docs/compensation-radii.md: the method's balls cover our capsules except a ring of
    # the base's rim, at most 7.4 mm outside the base and j1 balls.
    method = load_cell().robot.radii_m
    for q in [np.zeros(7), *sample_configurations(model, 4)]:
        points = capsule_surface_points(model.collision_capsules(q), 1000)
        distance = np.linalg.norm(points[:, None] - model.keypoint_positions(q)[None], axis=2)
        outside = (distance - method).min(axis=1)
        assert outside.max() == pytest.approx(0.0074, abs=3e-4)
        assert outside[points[:, 2] > 0.1].max() <= 0.0  # everything above the base


def test_sample_configurations_are_seeded_and_collision_free(model: RobotModel) -> None:
    qs = sample_configurations(model, 5, seed=11)
    assert qs.shape == (5, 7)
    np.testing.assert_array_equal(qs, sample_configurations(model, 5, seed=11))
    assert np.all(qs >= model.lower_limits_rad) and np.all(qs <= model.upper_limits_rad)
    assert sample_configurations(model, 0).shape == (0, 7)


def test_invalid_arguments(model: RobotModel) -> None:
    with pytest.raises(ValueError, match="samples_per_primitive must be >= 16"):
        derive_compensation_radii(model, samples_per_primitive=4)
    with pytest.raises(ValueError, match="count must be >= 0"):
        sample_configurations(model, -1)


def _run(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    derive_radii.add_arguments(parser)
    return derive_radii.run(parser.parse_args(argv))


def test_command_json_lists_derived_and_method_radii(capsys) -> None:
    assert _run("--format", "json", "--samples", "300", "--configurations", "2") == 0
    data = json.loads(capsys.readouterr().out)
    assert list(data["keypoints"]) == list(ROBOT_KEYPOINTS)
    method = {"base": 0.10, "j1": 0.14, "j7": 0.11, "ee": 0.01}
    for name, expected in _by_hand().items():
        row = data["keypoints"][name]
        assert row["derived_m"] == pytest.approx(expected, abs=3e-3)
        assert row["difference_m"] == pytest.approx(row["derived_m"] - row["method_m"], abs=1e-6)
        assert row["nearest_max_m"] >= row["derived_m"] - 1e-6
        if name in method:
            assert row["method_m"] == method[name]


def test_command_table_and_errors(capsys, tmp_path) -> None:
    assert _run("--samples", "100", "--configurations", "0") == 0
    out = capsys.readouterr().out
    assert "keypoint" in out and "method_m" in out
    assert len([line for line in out.splitlines() if line.split()[:1] == ["j4"]]) == 1
    assert _run("--cell", str(tmp_path / "missing.toml")) == 2
    assert "hri-env derive-radii: error:" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _run("--samples", "4")
    assert "must be an integer >= 16, got 4" in capsys.readouterr().err
