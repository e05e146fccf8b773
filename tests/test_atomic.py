"""Atomic writes: a failed write (disk full, read-only folder, crash) leaves the old file intact."""

import errno
import os
import stat
import subprocess

import pytest

from fcg.utils import atomic


def test_write_replaces_whole_file(tmp_path):
    target = tmp_path / "a.json"
    atomic.write_json(target, {"x": 1})
    atomic.write_json(target, {"x": 2})
    assert target.read_text().strip().endswith("}") and '"x": 2' in target.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]  # no temp files left


def test_exception_mid_write_keeps_old_content(tmp_path):
    target = tmp_path / "ckpt.bin"
    atomic.write_bytes(target, b"old")
    with pytest.raises(RuntimeError), atomic.atomic_open(target, "wb") as f:
        f.write(b"partial new")
        raise RuntimeError("crash while writing")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.bin"]


# Disk full (old content kept, no temp file, an FcgError naming the target):
# tests/test_reliability_foundation.py::test_disk_full_is_an_fcg_error_naming_the_target


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder writes fail in: a read-only bind mount as root (root ignores permissions), else chmod."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "f.txt").write_text("old")
    if os.geteuid() != 0:
        src.chmod(stat.S_IRUSR | stat.S_IXUSR)
        yield src
        src.chmod(stat.S_IRWXU)
        return
    mnt = tmp_path / "ro"
    mnt.mkdir()
    if subprocess.run(["mount", "--bind", "-o", "ro", str(src), str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot make a read-only mount here")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_read_only_folder_is_refused_and_old_file_kept(read_only_folder):
    with pytest.raises(OSError) as err:
        atomic.write_text(read_only_folder / "f.txt", "new")
    assert err.value.errno in (errno.EROFS, errno.EACCES, errno.EPERM)
    assert (read_only_folder / "f.txt").read_text() == "old"


def test_atomic_dir_replaces_only_when_complete(tmp_path):
    target = tmp_path / "instance"
    with atomic.atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("1")
    assert (target / "a.txt").read_text() == "1"
    with pytest.raises(ValueError), atomic.atomic_dir(target) as tmp:
        (tmp / "a.txt").write_text("2")
        raise ValueError("bake failed")
    assert (target / "a.txt").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["instance"]
    with atomic.atomic_dir(target) as tmp:
        (tmp / "b.txt").write_text("3")
    assert sorted(p.name for p in target.iterdir()) == ["b.txt"]
