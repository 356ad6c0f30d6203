"""How often a command parses its USD files: ``usd.kept_layers`` keeps each file read open for the block (one
parse for the target a run reads four times)."""

from __future__ import annotations

import gc
import shutil

from conftest import SAMPLE_DATA
from pxr import Sdf

from retarget.io import usd

CHARACTER = SAMPLE_DATA / "target_character.usda"


def _open(path) -> bool:
    """Whether usd-core holds ``path``'s layer open (in its registry) now."""
    gc.collect()
    return Sdf.Layer.Find(str(path)) is not None


def test_a_file_read_inside_kept_layers_stays_open_until_the_block_ends_and_is_read_again_after(tmp_path):
    target = tmp_path / "character.usda"
    shutil.copy(CHARACTER, target)
    usd.read_asset(target)
    assert not _open(target)  # outside a block, nothing is kept
    with usd.kept_layers():
        first = usd.read_asset(target)
        assert _open(target)
        usd.layer_files(target), usd.read_asset(target)  # found in the registry: the same layer
        with usd.kept_layers():  # an inner block is the outer one
            pass
        assert _open(target)
    assert not _open(target)
    target.write_text(target.read_text().replace("metersPerUnit = 0.01", "metersPerUnit = 0.02"))
    with usd.kept_layers():
        again = usd.read_asset(target)  # the file as it is now
    assert first.info.meters_per_unit == 0.01 and again.info.meters_per_unit == 0.02
