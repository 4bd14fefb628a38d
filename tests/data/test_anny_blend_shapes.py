"""The project's blend-shape reader against anny's own: the same tensors, bit for bit."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest
import torch

from rank3dgan.data.anny_model import _import_anny, read_blend_shape


class _Identity:
    """A world transformation that leaves the offsets as read."""

    def apply(self, x):
        return x


def _targets() -> list[Path]:
    import anny

    root = Path(anny.__file__).parent / "data"
    files = sorted(root.rglob("*.target.gz"))
    assert len(files) > 100, root
    return files[:: max(1, len(files) // 12)]  # a dozen, from every folder's part of the list


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_read_blend_shape_is_annys_reader_bit_for_bit(dtype):
    from anny.models import full_model

    _import_anny()
    original = full_model._anny_load_blend_shape
    assert full_model.load_blend_shape is read_blend_shape  # what anny's build now calls
    for path in _targets():
        fast = read_blend_shape(path, 20000, _Identity(), dtype)
        slow = original(path, 20000, _Identity(), dtype)
        assert fast.dtype == slow.dtype == dtype
        assert torch.equal(fast, slow), path


def test_a_repeated_index_keeps_its_last_line_and_bad_files_raise_as_annys(tmp_path):
    from anny.models import full_model

    _import_anny()
    good = tmp_path / "a.target.gz"
    with gzip.open(good, "wt") as f:
        f.write("2 0.5 1 -1\n0 0.25 0 0\n2 3 4 5\n")
    fast = read_blend_shape(good, 4, _Identity(), torch.float32)
    expected = torch.zeros(4, 3)
    expected[0] = torch.tensor([0.25, 0, 0])
    expected[2] = torch.tensor([3.0, 4, 5])
    assert torch.equal(fast, expected)
    assert torch.equal(fast, full_model._anny_load_blend_shape(good, 4, _Identity(), torch.float32))
    # An index past the template and a short line: anny's own checks raise.
    for text in ("9 0 0 0\n", "1 0 0\n"):
        bad = tmp_path / "bad.target.gz"
        with gzip.open(bad, "wt") as f:
            f.write(text)
        with pytest.raises(AssertionError):
            read_blend_shape(bad, 4, _Identity(), torch.float32)
