"""A generated hostile-input suite: every header field of a USD clip and a BVH clip set to 0, negative, huge,
NaN and a wrong type, and every output path aliasing every input, through the CLI on real (tiny) files.

What must hold for every case: exit code 0 or 1 (never a traceback, never 70 for bad input), a refusal is one
line on stderr naming the file, no partial file is left, and the inputs are byte-identical afterwards.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA
from hostile_files import NAMES, bvh_text, usd_clip

from retarget_cli.main import cli

ROBOT = SAMPLE_DATA / "target_robot.usda"
HOSTILE = {"zero": "0", "negative": "-3", "huge": "1e300", "nan": "nan", "word": '"abc"'}
"""The values every field takes (``word``: the wrong type)."""

USD_FIELDS = {
    "metersPerUnit": "metersPerUnit = 1",
    "timeCodesPerSecond": "timeCodesPerSecond = 30",
    "framesPerSecond": "framesPerSecond = 30",
    "startTimeCode": "startTimeCode = 0",
    "endTimeCode": "endTimeCode = 2",
    "upAxis": 'upAxis = "Y"',
}
"""Stage metadata lines of :func:`usd_clip`'s file, each replaced by ``NAME = VALUE``."""

PRIM_FIELDS = {
    "skelroot scale": ('def SkelRoot "Root"\n{', 'def SkelRoot "Root"\n{\n    double3 xformOp:scale = ({v}, {v}, {v})\n'
                       '    uniform token[] xformOpOrder = ["xformOp:scale"]'),
    "skelroot translate": ('def SkelRoot "Root"\n{', 'def SkelRoot "Root"\n{\n    double3 xformOp:translate = '
                           '({v}, 0, 0)\n    uniform token[] xformOpOrder = ["xformOp:translate"]'),
    "root translation": ("0: [(0, 1, 0)", "0: [({v}, 1, 0)"),
    "first rotation": ("0: [(0.9951676,", "0: [({v},"),
}  # fmt: skip
"""Values inside the file: a transform above the skeleton, an animated translation and a rotation."""

COLUMNS = 6 + 3 * (len(NAMES) - 1)


def _bvh_cases() -> dict[str, str]:
    cases = {}
    for name, v in HOSTILE.items():
        word = v.strip('"')
        cases[f"frames {name}"] = bvh_text(frames_field=word)
        cases[f"frame time {name}"] = bvh_text(frame_time=word)
        cases[f"root offset {name}"] = bvh_text(offsets=[f"{word} 0 0", *bvh_offsets()[1:]])
        cases[f"leg offset {name}"] = bvh_text(offsets=[*bvh_offsets()[:4], f"0 {word} 0", *bvh_offsets()[5:]])
        cases[f"motion value {name}"] = bvh_text(motion=["0 " + word + " " + " ".join(["1"] * (COLUMNS - 2))] * 3)
        channels = bvh_text().replace("CHANNELS 3 Zrotation", f"CHANNELS {word} Zrotation", 1)
        cases[f"channel count {name}"] = channels
    cases["ok"] = bvh_text()
    cases["frames more than given"] = bvh_text(frames_field="4")
    cases["frames fewer than given"] = bvh_text(frames_field="2")
    cases["empty"] = ""
    cases["header only"] = bvh_text().split("MOTION")[0]
    cases["binary"] = "\x00\x01\x02HIERARCHY"
    return cases


def bvh_offsets():
    from hostile_files import OFFSETS

    return list(OFFSETS)


def _usd_cases(ok_text: str) -> dict[str, str]:
    cases = {}
    for field, line in USD_FIELDS.items():
        for name, v in HOSTILE.items():
            cases[f"{field} {name}"] = ok_text.replace(line, f"{line.split(' = ')[0]} = {v}", 1)
    for field, (old, new) in PRIM_FIELDS.items():
        for name, v in HOSTILE.items():
            if name == "word":
                continue  # a word inside a tuple is a syntax error, covered by the metadata cases
            cases[f"{field} {name}"] = ok_text.replace(old, new.replace("{v}", v), 1)
    cases["ok"] = ok_text
    cases["truncated"] = ok_text[: len(ok_text) // 2]
    cases["no skeleton"] = '#usda 1.0\ndef Xform "A" {}\n'
    return cases


def _check(result, files: list[Path], before: dict[Path, bytes], folder: Path, blame: Path) -> None:
    """The rules every case keeps."""
    assert result.exit_code in (0, 1), (result.exit_code, result.output)
    assert "Traceback" not in result.output and "internal error" not in result.output, result.output
    if result.exit_code == 1:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, result.stderr
        assert blame.name in lines[0], (blame, lines[0])
    assert not [p.name for p in folder.rglob("*") if ".partial-" in p.name]
    for p in files:
        assert p.read_bytes() == before[p], p


@pytest.fixture(scope="module")
def ok_usd(tmp_path_factory) -> str:
    return usd_clip(tmp_path_factory.mktemp("ok") / "ok.usda").read_text()


def _inputs(tmp_path: Path, name: str, text: str, suffix: str) -> tuple[Path, Path, dict[Path, bytes]]:
    clip = tmp_path / f"clip{suffix}"
    clip.write_text(text, encoding="utf-8", errors="surrogateescape")
    target = tmp_path / "robot.usda"
    shutil.copy(ROBOT, target)
    return clip, target, {clip: clip.read_bytes(), target: target.read_bytes()}


def _inspect_and_run(tmp_path: Path, case: str, text: str, suffix: str) -> None:
    """``inspect`` and ``run --report`` on the case's clip, each keeping the rules; the unedited clip runs."""
    clip, target, before = _inputs(tmp_path, case, text, suffix)
    runner = CliRunner()
    _check(runner.invoke(cli, ["inspect", str(clip)]), [clip, target], before, tmp_path, clip)
    out, report = tmp_path / "o.usda", tmp_path / "r.json"
    # --allow-partial: the tiny clip is not a whole humanoid, and mapping is not what these cases test
    argv = ["run", str(clip), str(target), "-o", str(out), "--report", str(report), "-q", "--allow-partial"]
    r = runner.invoke(cli, argv)
    _check(r, [clip, target], before, tmp_path, clip)
    assert out.exists() == (r.exit_code == 0) == report.exists()
    if case == "ok":
        assert r.exit_code == 0, r.output  # so the refusals above are the hostile values' doing
    if r.exit_code == 0:
        assert "NaN" not in report.read_text() and "Infinity" not in report.read_text()


@pytest.mark.parametrize("case", sorted(_bvh_cases()))
def test_hostile_bvh(tmp_path, case):
    _inspect_and_run(tmp_path, case, _bvh_cases()[case], ".bvh")


@pytest.mark.parametrize("case", sorted(_usd_cases("x")))
def test_hostile_usd(tmp_path, case, ok_usd):
    _inspect_and_run(tmp_path, case, _usd_cases(ok_usd)[case], ".usda")


ALIASES = ("same", "dotdot", "symlink", "hardlink", "case")


def _alias(path: Path, how: str, folder: Path) -> Path:
    sub = folder / "sub"
    sub.mkdir(exist_ok=True)
    if how == "same":
        return path
    if how == "dotdot":
        return sub / ".." / path.name
    if how == "symlink":
        link = sub / f"link{path.suffix}"
        link.symlink_to(path)
        return link
    if how == "hardlink":
        hard = sub / f"hard{path.suffix}"
        os.link(path, hard)
        return hard
    return path.with_name(path.name.upper())


@pytest.mark.parametrize("how", ALIASES)
@pytest.mark.parametrize("output", ["-o", "--rrd", "--report"])
@pytest.mark.parametrize("which", ["source", "target", "config"])
def test_every_output_aliasing_every_input(tmp_path, which, output, how):
    source = tmp_path / "src.bvh"
    source.write_text(bvh_text())
    target = tmp_path / "robot.usda"
    shutil.copy(ROBOT, target)
    config = tmp_path / "c.toml"
    assert CliRunner().invoke(cli, ["map", str(source), str(target), "-o", str(config)]).exit_code == 0
    inputs = {"source": source, "target": target, "config": config}
    before = {p: p.read_bytes() for p in inputs.values()}
    victim = _alias(inputs[which], how, tmp_path)
    outs = {"-o": tmp_path / "o.usda", "--rrd": tmp_path / "o.rrd", "--report": tmp_path / "o.json"}
    outs[output] = victim
    args = ["run", str(source), str(target), "-c", str(config), "--force", "-q"]
    for flag, path in outs.items():
        args += [flag, str(path)]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 1, r.output
    line = r.stderr.strip()
    assert "\n" not in line and ("input" in line or "must end in" in line), line
    for p, data in before.items():
        assert p.read_bytes() == data
    leftovers = {p.name for p in tmp_path.iterdir()} - {"src.bvh", "robot.usda", "c.toml", "sub"}
    assert not leftovers, leftovers
