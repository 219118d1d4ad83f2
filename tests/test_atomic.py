"""Files are written atomically and with the mode any tool gives them: the umask, or the file's own."""
from __future__ import annotations

import os
import stat

import pytest

from markeropt.io.atomic import write_atomic


@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


@pytest.mark.parametrize("mask, want", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_a_new_file_honours_the_umask(tmp_path, umask, mask, want):
    """Mutation guarded: mkstemp's private 0600 left on the result (a ROS node could not read map.txt)."""
    umask(mask)
    write_atomic(tmp_path / "out.json", "{}")
    assert stat.S_IMODE((tmp_path / "out.json").stat().st_mode) == want


def test_an_existing_file_keeps_its_mode_and_no_temporary_is_left(tmp_path, umask):
    p = tmp_path / "map.txt"
    p.write_text("old")
    p.chmod(0o640)
    umask(0o077)
    write_atomic(p, b"new")
    assert p.read_text() == "new" and stat.S_IMODE(p.stat().st_mode) == 0o640
    assert [q.name for q in tmp_path.iterdir()] == ["map.txt"]
