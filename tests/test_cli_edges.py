"""Edges a first user found on the merged tool: each refused in one line naming the file, exit 1, nothing written."""

from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
CHARACTER = SAMPLE_DATA / "target_character.usda"


def _one_line_refusal(result, *words) -> str:
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output, result.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_a_layer_onto_a_robot_is_refused_before_any_work(tmp_path, test_robot):
    out = tmp_path / "m.npz"
    r = CliRunner().invoke(cli, ["run", str(SOURCE), str(test_robot), "-o", str(out), "--layer"])
    _one_line_refusal(r, str(out), "--layer")
    assert not out.exists()


def test_a_frame_rate_beyond_reason_is_refused(tmp_path):
    out = tmp_path / "o.usda"
    for fps in ("1e6", "1e300"):
        r = CliRunner().invoke(cli, ["run", str(SOURCE), str(CHARACTER), "-o", str(out), "--fps", fps])
        _one_line_refusal(r, str(SOURCE), "frame rate")
        assert not out.exists()


def test_a_reference_frame_outside_the_clip_names_no_none(tmp_path):
    r = CliRunner().invoke(cli, ["run", str(SOURCE), str(CHARACTER), "-o", str(tmp_path / "o.usda"),
                                 "--reference-frame", "99999"])  # fmt: skip
    line = _one_line_refusal(r, "99999")
    assert "None" not in line


def test_inspect_of_an_unknown_kind_lists_what_is_read(tmp_path):
    npz = tmp_path / "motion.npz"
    npz.write_bytes(b"")
    line = _one_line_refusal(CliRunner().invoke(cli, ["inspect", str(npz)]), str(npz))
    for ext in (".usda", ".bvh", ".xml", ".urdf"):
        assert ext in line


def test_force_never_replaces_a_layer_the_target_is_made_of(tmp_path):
    """``--force`` replaces an earlier output, never a file the target composes (a sublayer), which would destroy
    the asset."""
    import shutil

    base = tmp_path / "base.usda"
    shutil.copy(CHARACTER, base)
    lay = tmp_path / "lay.usda"
    lay.write_text("#usda 1.0\n(\n    subLayers = [@./base.usda@]\n)\n")
    before = base.read_bytes()
    for extra in ([], ["--layer"]):
        r = CliRunner().invoke(cli, ["run", str(SOURCE), str(lay), "-o", str(base), "--force", *extra])
        _one_line_refusal(r, "base.usda")
        assert base.read_bytes() == before


def test_a_target_among_the_clips_is_not_a_clip(tmp_path):
    import shutil

    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(SOURCE, lib / "walk.usda")
    shutil.copy(SAMPLE_DATA / "target_robot.usda", lib / "robot.usda")
    r = CliRunner().invoke(cli, ["batch", str(lib), "--target", str(lib / "robot.usda"), "--out-dir",
                                 str(tmp_path / "out"), "-j", "1", "-q"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["summary.csv", "summary.json", "walk.usdc"]


def test_a_one_frame_robot_run_prints_no_none(tmp_path, test_robot):
    r = CliRunner().invoke(cli, ["run", str(SOURCE), str(test_robot), "-o", str(tmp_path / "m.npz"), "--frames", "0:1"])
    assert r.exit_code == 0, r.output
    assert "None" not in r.output and "one frame: no joint speeds" in r.output


def test_a_batch_onto_a_robot_with_a_layer_is_refused_before_any_clip(tmp_path, test_robot):
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["batch", str(SOURCE), "--target", str(test_robot), "--out-dir", str(out), "--layer"])
    _one_line_refusal(r, "--layer")
    assert not out.exists()
