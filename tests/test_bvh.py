"""The BVH reader, on the real CMU clip and on small files written here."""

import numpy as np
import pytest

from retarget.errors import InputFileError
from retarget.io import usd
from retarget.io.bvh import guess_meters_per_unit, read_bvh
from retarget.rotations import euler_to_quat

TWO_JOINTS = """HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {order}
  JOINT Arm
  {{
    OFFSET 10 0 0
    CHANNELS 3 {order}
    End Site
    {{
      OFFSET 0 5 0
    }}
  }}
}}
MOTION
Frames: 2
Frame Time: 0.0333333
1 90 3 10 20 30 40 50 60
0 90 0 0 0 0 0 0 90
"""


def _write(tmp_path, text, name="clip.bvh"):
    p = tmp_path / name
    p.write_bytes(text.encode())
    return p


def test_cmu_clip(cmu_bvh, tmp_path):
    anim = read_bvh(cmu_bvh)
    skel = anim.skeleton
    assert skel.num_joints == 31 and anim.num_frames == 2752 and anim.time_codes_per_second == 120
    assert skel.names[:3] == ("Hips", "LHipJoint", "LeftUpLeg")
    # CMU units (inches / 0.45) are recognised from the height
    assert anim.skeleton.rest_translations[3, 1] == pytest.approx(-6.72613 * 0.0254 / 0.45)
    # the clip stands on the ground: the lowest joint touches y ~ 0 and the body is ~1.7 m with the head top
    pos = anim.world_positions()
    assert 0.0 < pos[..., 1].min() < 0.1
    # joint world positions from our FK equal those usd-core computes from the written file
    out = usd.write_asset(tmp_path / "cmu.usdc", skel, anim)
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(out))
    sq = UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Root/Skeleton")))
    assert stage.GetTimeCodesPerSecond() == 120
    for f in (0, 1000, 2751):
        theirs = np.array(sq.ComputeJointWorldTransforms(UsdGeom.XformCache(f)))[:, 3, :3]
        np.testing.assert_allclose(pos[f], theirs, atol=1e-5)


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_every_channel_order(tmp_path, order):
    channels = " ".join(f"{a}rotation" for a in order)
    anim = read_bvh(_write(tmp_path, TWO_JOINTS.format(order=channels)), meters_per_unit=0.01)
    expected = euler_to_quat(np.radians([40.0, 50, 60]), order)
    assert abs(abs(np.dot(anim.rotations[0, 1], expected)) - 1) < 1e-12
    np.testing.assert_allclose(anim.translations[0, 0], [0.01, 0.9, 0.03])
    np.testing.assert_allclose(anim.translations[0, 1], [0.1, 0, 0])
    assert anim.time_codes_per_second == 30 and anim.num_frames == 2


def test_crlf_and_tabs(tmp_path):
    text = TWO_JOINTS.format(order="Zrotation Yrotation Xrotation").replace("  ", "\t").replace("\n", "\r\n")
    anim = read_bvh(_write(tmp_path, text), meters_per_unit=1)
    assert anim.num_frames == 2
    np.testing.assert_allclose(anim.world_positions()[1, 1], [10, 90, 0], atol=1e-9)
    np.testing.assert_allclose(
        anim.world_positions()[0, 1][1], 90 + 10 * np.sin(np.radians(10)) * np.cos(np.radians(20)), atol=1e-9
    )


def test_zero_length_joints_and_three_channel_root(tmp_path):
    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT LHipJoint
  {
    OFFSET 0 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -1 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.01
0 0 0 0 0 0
"""
    anim = read_bvh(_write(tmp_path, text), meters_per_unit=1)
    assert anim.skeleton.num_joints == 2 and anim.time_codes_per_second == 100
    assert anim.skeleton.bone_lengths[1] == 0


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation"), "declares 4 channels"),
        (lambda t: t.replace("0 90 0 0 0 0 0 0 90\n", "0 90 0 0 0 0\n"), "truncated motion"),
        (lambda t: t.replace("Frames: 2", "Frames: 5"), "truncated motion: 5 frames"),
        (lambda t: t.replace("1 90 3 10", "1 90 3 oops 10"), "values more than"),
        (lambda t: t.replace("1 90 3 10", "1 90 x 10"), "not a number"),
        (lambda t: t.replace("1 90 3 10", "1 90 E 10"), "not a number: 'E'"),  # looks numeric, is not
        (lambda t: t.replace("1 90 3 10", "1 90 1e 10"), "not a number: '1e'"),
        (lambda t: t.replace("HIERARCHY", "HELLO"), "not a BVH file"),
        (lambda t: t.split("MOTION")[0], "expected 'MOTION'"),
        (lambda t: t.replace("Frame Time: 0.0333333", "Frame Time: 0"), "Frame Time must be positive"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, edit, message):
    p = _write(tmp_path, edit(TWO_JOINTS.format(order="Xrotation Yrotation Zrotation")))
    with pytest.raises(InputFileError, match=message) as info:
        read_bvh(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_bvh(tmp_path / "none.bvh")


def test_unit_guess():
    assert guess_meters_per_unit(170) == 0.01
    assert guess_meters_per_unit(1.7) == 1.0
    assert guess_meters_per_unit(1700) == 0.001
    assert guess_meters_per_unit(30) == pytest.approx(0.0254 / 0.45)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("0 90 0 0 0 0 0 0 90", "0 90 0 0 nan 0 0 0 90"), "line 20: motion frame 1 holds NaN"),
        (lambda t: t.replace("1 90 3 10", "1 90 3 inf"), "line 19: motion frame 0 holds NaN or infinite"),
        (
            lambda t: t.replace("0 90 0 0 0 0 0 0 90", "0 90 0 0 0 0 0 0 2e9"),
            "line 20: motion frame 1 holds a value beyond",
        ),  # fmt: skip
        # a frame wrapped over two lines: the line that holds the bad value
        (lambda t: t.replace("0 90 0 0 0 0 0 0 90", "0 90 0 0\n0 0 0 -inf 90"), "line 21: motion frame 1 holds NaN"),
        # the first bad line is named even when a later one has another problem
        (lambda t: t.replace("1 90 3 10", "1 90 nan 10").replace("0 0 0 0 90", "0 0 0 0 90 7"), "line 19: .*NaN"),
        (lambda t: t.replace("1 90 3 10", "1 90 1e10 10").replace("Frames: 2", "Frames: 3"), "line 19: .*beyond"),
    ],
)
def test_bad_values_name_their_line(tmp_path, edit, message):
    """The motion's values are checked a chunk at a time; the message still names the first line that holds a bad
    one, before any later problem (too many values, a truncated motion)."""
    p = _write(tmp_path, edit(TWO_JOINTS.format(order="Xrotation Yrotation Zrotation")))
    with pytest.raises(InputFileError, match=message) as info:
        read_bvh(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def _many_frames(count: int, wrap_at: int | None = None) -> str:
    """TWO_JOINTS with ``count`` frames of distinct values; frame ``wrap_at`` over two lines."""
    head = TWO_JOINTS.format(order="Xrotation Yrotation Zrotation").split("MOTION")[0]
    rows = []
    for f in range(count):
        values = [f"{0.01 * f + k:.4f}" for k in range(9)]
        rows.append(" ".join(values) if f != wrap_at else " ".join(values[:4]) + "\n" + " ".join(values[4:]))
    return f"{head}MOTION\nFrames: {count}\nFrame Time: 0.0333333\n" + "\n".join(rows) + "\n"


def test_many_frames_read_the_same_wrapped_or_not_and_name_the_first_bad_line(tmp_path):
    """Whole-line frames are converted many at a time (bvh.ROWS_AT_ONCE): the values are those of a frame
    wrapped over two lines (read line by line), and an error among them names the line a line-by-line read
    stops at, whatever comes after it."""
    from retarget.io import bvh

    count = bvh.ROWS_AT_ONCE * 2 + 37
    plain = read_bvh(_write(tmp_path, _many_frames(count), "plain.bvh"), meters_per_unit=1)
    wrapped = read_bvh(_write(tmp_path, _many_frames(count, wrap_at=300), "wrapped.bvh"), meters_per_unit=1)
    assert plain.num_frames == count
    assert np.array_equal(plain.translations, wrapped.translations)
    assert np.array_equal(plain.rotations, wrapped.rotations)
    lines = _many_frames(count).splitlines()
    first = next(k for k, line in enumerate(lines) if line.startswith("Frame Time")) + 1  # frame 0's, from 0
    for frame, bad, message in ((5, "x", "not a number: 'x'"), (300, "nan", "frame 300 holds NaN"),
                                (count - 2, "1e300", "beyond")):  # fmt: skip
        edited = list(lines)
        at = first + frame
        edited[at] = edited[at].replace(edited[at].split()[2], bad, 1)
        edited[at + 1] += " 7"  # the next line has one value too many: found after, not said first
        with pytest.raises(InputFileError, match=f"line {at + 1}: .*{message}"):
            read_bvh(_write(tmp_path, "\n".join(edited) + "\n", f"bad{frame}.bvh"), meters_per_unit=1)
