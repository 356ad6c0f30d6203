"""``[constraints.JOINT]`` tables: every type read back, every mistake refused with the key that holds it."""

from __future__ import annotations

import pytest

from retarget.constraints import Cone, Hinge, Kusudama, Twist
from retarget.constraints.tables import constraint_from_table
from retarget.errors import ConfigError

WHERE = "constraints.LeftArm"


def test_each_type_is_read():
    assert constraint_from_table({"type": "hinge", "axis": [1, 0, 0], "min": 0, "max": 150}, WHERE) == Hinge(
        (1.0, 0.0, 0.0), 0.0, 150.0
    )
    cone = constraint_from_table({"type": "cone", "direction": [0, -1, 0], "angle": 60, "twist": [-30, 30]}, WHERE)
    assert cone == Kusudama((Cone((0.0, -1.0, 0.0), 60.0),), (-30.0, 30.0))
    table = {
        "type": "kusudama",
        "cones": [{"direction": [0, -1, 0], "angle": 60}, {"direction": [0, 0, 1], "angle": 40}],
        "twist": [-60, 60],
        "twist_axis": [0, -1, 0.5],
    }
    k = constraint_from_table(table, WHERE)
    assert isinstance(k, Kusudama) and len(k.cones) == 2 and k.twist == (-60.0, 60.0)
    assert k.twist_axis == (0.0, -1.0, 0.5)
    assert constraint_from_table({"type": "twist-only", "min": -90, "max": 90}, WHERE) == Twist(-90.0, 90.0)
    assert constraint_from_table({"type": "twist", "min": -90, "max": 90}, WHERE) == Twist(-90.0, 90.0)


@pytest.mark.parametrize(
    ("table", "key", "reason"),
    [
        ({"type": "ball"}, "type", "unknown constraint type 'ball'; expected one of hinge, cone, kusudama"),
        ({"axis": [1, 0, 0]}, "type", "is missing"),
        ({"type": 3}, "type", "unknown constraint type 3"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": 0, "max": 10, "stiff": 1}, "stiff", "unknown key"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": 0}, "max", "is missing"),
        ({"type": "hinge", "axis": [0, 0, 0], "min": 0, "max": 10}, "axis", "zero length"),
        ({"type": "hinge", "axis": [1, 0], "min": 0, "max": 10}, "axis", "expected three numbers"),
        ({"type": "hinge", "axis": "x", "min": 0, "max": 10}, "axis", "expected three numbers"),
        ({"type": "hinge", "axis": [1, "a", 0], "min": 0, "max": 10}, "axis[1]", "expected a number"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": 10, "max": -10}, "min", "range is inverted"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": 10, "max": 10}, "min", "range is empty"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": -200, "max": 10}, "min", "outside the allowed -180..180"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": True, "max": 10}, "min", "expected a number"),
        ({"type": "hinge", "axis": [1, 0, 0], "min": 0, "max": float("nan")}, "max", "finite"),
        ({"type": "twist-only", "min": 0, "max": 190}, "max", "outside the allowed -180..180"),
        ({"type": "cone", "direction": [0, 1, 0]}, "angle", "is missing"),
        ({"type": "cone", "direction": [0, 1, 0], "angle": 0}, "angle", "outside the allowed range (0, 180]"),
        ({"type": "cone", "direction": [0, 1, 0], "angle": 200}, "angle", "outside the allowed range (0, 180]"),
        ({"type": "cone", "direction": [0, 1, 0], "angle": 30, "twist": [10]}, "twist", "expected [min, max]"),
        ({"type": "cone", "direction": [0, 1, 0], "angle": 30, "twist": [20, -20]}, "twist[0]", "inverted"),
        ({"type": "cone", "direction": [0, 1, 0], "angle": 30, "twist_axis": [0, 0, 0]}, "twist_axis", "zero"),
        ({"type": "kusudama"}, "cones", "is missing"),
        ({"type": "kusudama", "cones": []}, "cones", "needs 1 to 8 cones, got 0"),
        ({"type": "kusudama", "cones": {"direction": [0, 1, 0]}}, "cones", "expected a list"),
        ({"type": "kusudama", "cones": [{"direction": [0, 1, 0], "angle": 30}] * 9}, "cones", "got 9"),
        ({"type": "kusudama", "cones": [{"direction": [0, 1, 0], "angle": 30}, 5]}, "cones[1]", "expected a table"),
        ({"type": "kusudama", "cones": [{"direction": [0, 1, 0], "radius": 30}]}, "cones[0].radius", "unknown key"),
        ({"type": "kusudama", "cones": [{"direction": [0, 1, 0]}]}, "cones[0].angle", "is missing"),
        ({"type": "kusudama", "cones": [{"direction": [0, 1, 0], "angle": -5}]}, "cones[0].angle", "outside"),
        (
            {
                "type": "kusudama",
                "cones": [{"direction": [0, 1, 0], "angle": 30}, {"direction": [0, -1, 0], "angle": 30}],
            },
            "cones",
            "cones[0] and cones[1] point (almost) opposite ways",
        ),
        (
            {
                "type": "kusudama",
                "cones": [{"direction": [0, 1, 0], "angle": 100}, {"direction": [1, 0, 0], "angle": 90}],
            },
            "cones",
            "half-angles adding up to 190 degrees",
        ),
    ],
)
def test_mistakes_name_the_key(table, key, reason):
    with pytest.raises(ConfigError) as err:
        constraint_from_table(table, WHERE, "rig.toml")
    assert err.value.path == "rig.toml"
    assert err.value.key == f"{WHERE}.{key}"
    assert reason in err.value.reason
    assert str(err.value).startswith(f"rig.toml: {WHERE}.{key}: ")


def test_a_table_that_is_not_a_table():
    with pytest.raises(ConfigError, match="expected a table"):
        constraint_from_table([1, 2], WHERE)
