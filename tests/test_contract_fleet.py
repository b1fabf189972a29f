"""The fleet naming rule: ids sort in robot order, fiducials and ports follow the index."""

import pytest

from components import contract


def test_ids_sort_in_robot_order_at_every_size():
    for n in (1, 9, 10, 99, 100, 120):
        ids = contract.fleet_robot_ids(n)
        assert len(ids) == n and len(set(ids)) == n
        assert list(ids) == sorted(ids)
    assert contract.fleet_robot_ids(3) == ("r01", "r02", "r03")
    assert contract.fleet_robot_ids(100)[0] == "r001"


def test_fiducial_and_port_follow_the_index():
    assert [contract.fleet_fiducial(i) for i in range(3)] == [1, 2, 3]
    assert contract.fleet_port(8888, 4) == 8892


def test_an_empty_fleet_is_refused():
    with pytest.raises(ValueError, match="at least one robot"):
        contract.fleet_robot_ids(0)
