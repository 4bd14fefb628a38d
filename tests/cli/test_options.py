"""KEY=VALUE options (`prepare --option`, `baseline train --set`)."""

from __future__ import annotations

import pytest

from rank3dgan.cli.options import key_values


def test_values_are_json_where_they_parse():
    got = key_values(["k=3", "scale=0.5", "flag=true", "widths=[64, 32]", "path=a/b=c"], "--set")
    assert got == {"k": 3, "scale": 0.5, "flag": True, "widths": [64, 32], "path": "a/b=c"}


@pytest.mark.parametrize("item", ["oops", "=3"])
def test_a_malformed_item_names_the_flag(item):
    with pytest.raises(ValueError, match=f"--option '{item}' must look like KEY=VALUE"):
        key_values([item], "--option")
