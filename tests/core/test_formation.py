"""The formation file's schema, its refusals, the named shapes and the start poses."""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
import pytest
from support import REPO

from components.core.formation import (
    BODY_RADIUS_M,
    D_S,
    HEXAGON_SPACING_M,
    SHAPES,
    SPACING_M,
    START_GAP_M,
    FormationError,
    centre_trajectory,
    formation_from_mapping,
    named_formation,
    start_poses,
)
from components.formation_file import load_formation
from components.settings import ConfigError

FORMATIONS = REPO / "deploy" / "formations"


def tri(**extra):
    """A 3-robot triangle, robot 0 leading, plus ``extra`` tables."""
    data = {
        "formation": {
            "offsets": [[0.0, 0.5], [0.5, -0.25], [-0.5, -0.25]],
            "edges": [[0, 1], [1, 2]],
            "leaders": [0],
            "trajectory": "static",
        }
    }
    for table, value in extra.items():
        data.setdefault(table, {}).update(value)
    return data


def write(tmp_path, text: str) -> str:
    path = tmp_path / "f.toml"
    path.write_text(text)
    return str(path)


def test_a_file_reads_into_its_parts():
    f = formation_from_mapping(tri(arena={"width_m": 3.0}), 3)
    assert f.n == 3
    assert f.neighbours(1) == (0, 2)
    assert f.neighbours(0) == (1,)
    assert f.arena == (3.0, 4.0)
    assert f.start is None
    np.testing.assert_array_equal(f.adjacency(), [[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    np.testing.assert_array_equal(f.pinning(), [1, 0, 0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"formation": {"offsets": [[0.0, 0.5], [0.5, -0.25]]}}, "must hold 3 offsets"),
        ({"formation": {"edges": [[0, 1], [1, 3]]}}, "edges[1] names robot 3, which does not"),
        ({"formation": {"edges": [[0, 1]]}}, "leave robot(s) [2] with no path to a leader"),
        ({"formation": {"offsets": [[0, 0], [0.3, 0], [1, 1]]}}, "robots 0 and 1 0.300 m apart"),
        ({"formation": {"leaders": [5]}}, "leaders[0] robot 5 does not exist"),
        ({"formation": {"edges": [[0, 0], [1, 2]]}}, "joins robot 0 to itself"),
        ({"formation": {"trajectory": "spiral"}}, "trajectory must be one of"),
        ({"formation": {"leaders": [], "edges": [[0, 1]]}}, "split a leaderless formation"),
        ({"start": {"poses": [[0, 0, 0], [1, 0, 0]]}}, "start.poses must hold 3 poses"),
        (
            {"start": {"poses": [[0, 0, 0], [0.3, 0, 0], [1, 1, 0]]}},
            "overlap the bodies of robots 0",
        ),
        ({"start": {"poses": [[0, 0, 0], [3.2, 0, 0], [1, 1, 0]]}}, "outside the 6.4 x 4 m arena"),
        ({"arena": {"depth_m": 1.0}}, "arena.depth_m is not a key of [arena]"),
        ({"fleet": {}}, "fleet is not a table of a formation file"),
    ],
)
def test_every_bad_input_is_one_line_naming_it(tmp_path, change, message):
    data = tri()
    for table, value in change.items():
        data.setdefault(table, {}).update(value)
    with pytest.raises(FormationError) as exc:
        formation_from_mapping(data, 3)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def test_a_bad_file_names_the_file_and_the_key(tmp_path):
    path = write(
        tmp_path,
        "[formation]\noffsets = [[0, 0], [1, 0]]\nedges = [[0, 2]]\nleaders = [0]\n",
    )
    with pytest.raises(ConfigError) as exc:
        load_formation(path, 2)
    assert str(exc.value) == (
        f"{path}: formation.edges[0] names robot 2, which does not exist (robots 0..1)"
    )


def test_a_file_of_another_size_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"hexagon.toml: formation.offsets must hold 4 offsets"):
        load_formation(str(FORMATIONS / "hexagon.toml"), 4)


def test_n_below_one_is_refused():
    with pytest.raises(ConfigError, match=r"--formation hexagon: robots must be >= 1"):
        load_formation("hexagon", 0)
    with pytest.raises(FormationError, match="robots must be >= 1"):
        formation_from_mapping(tri(), 0)


def test_an_unknown_name_is_refused():
    with pytest.raises(ConfigError, match=r"formation must be one of \['line'"):
        load_formation("pentagram", 5)


def test_the_trajectory_can_be_replaced():
    f = load_formation("wedge", 4, trajectory="circle")
    assert f.trajectory == "circle"
    with pytest.raises(ConfigError, match=r"formation\.trajectory must be one of"):
        load_formation("wedge", 4, trajectory="spiral")


def test_the_hexagon_of_six_is_the_regular_hexagon():
    f = named_formation("hexagon", 6)
    o = np.array(f.offsets)
    np.testing.assert_allclose(np.hypot(*o.T), HEXAGON_SPACING_M, atol=1e-9)  # circumradius
    angles = np.sort(np.mod(np.arctan2(o[:, 1], o[:, 0]), 2 * math.pi))
    np.testing.assert_allclose(np.diff(angles), math.pi / 3, atol=1e-9)
    assert len(f.edges) == 9  # the ring and the three diagonals
    assert f.leaders == (0,)


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 7, 10, 20, 50])
def test_every_shape_is_centred_spaced_and_led_for_any_n(name, n):
    f = named_formation(name, n)  # its checks passed: every robot reaches the leader
    o = np.array(f.offsets)
    assert f.n == n
    np.testing.assert_allclose(o.mean(axis=0), 0.0, atol=1e-8)
    if n > 1:
        closest = min(math.dist(o[i], o[j]) for i, j in combinations(range(n), 2))
        spacing = HEXAGON_SPACING_M if name == "hexagon" else SPACING_M
        assert closest == pytest.approx(spacing, abs=1e-6)
        # offsets are points p: bodies at the formation are >= spacing - 2 h apart
        assert closest - 2 * 0.1 >= D_S


def test_the_shipped_hexagon_is_the_generated_one():
    shipped = load_formation(str(FORMATIONS / "hexagon.toml"), 6)
    generated = named_formation("hexagon", 6)
    np.testing.assert_allclose(shipped.offsets, generated.offsets, atol=1e-8)
    assert shipped.edges == generated.edges
    assert load_formation(str(FORMATIONS / "hexagon-rendezvous.toml"), 6).leaderless
    assert load_formation(str(FORMATIONS / "wedge-circle.toml"), 4).trajectory == "circle"


@pytest.mark.parametrize("seed", range(1, 21))
def test_drawn_start_poses_are_in_the_arena_and_apart(seed):
    f = named_formation("hexagon", 6)
    poses = start_poses(f, seed)
    assert poses.shape == (6, 3)
    a = poses[:, :2]
    assert np.all(np.abs(a[:, 0]) <= 3.2 - BODY_RADIUS_M)
    assert np.all(np.abs(a[:, 1]) <= 2.0 - BODY_RADIUS_M)
    assert min(math.dist(a[i], a[j]) for i, j in combinations(range(6), 2)) >= START_GAP_M
    np.testing.assert_array_equal(poses, start_poses(f, seed))  # the seed decides


def test_start_poses_of_the_file_win_over_the_seed():
    f = formation_from_mapping(tri(start={"poses": [[0, 0, 0], [1, 0, 1], [0, 1, 2]]}))
    np.testing.assert_array_equal(start_poses(f, 5)[:, 2], [0, 1, 2])


def test_a_crowded_arena_says_so():
    f = named_formation("circle", 50, arena=(2.0, 2.0))
    with pytest.raises(FormationError, match="has no room for robot"):
        start_poses(f, 1)


def test_the_centre_holds_the_arena_centre_or_moves():
    np.testing.assert_array_equal(centre_trajectory("static")(12.0).p, [0.0, 0.0])
    assert np.hypot(*centre_trajectory("circle")(7.0).p) == pytest.approx(0.8)
