"""sagin.atomic: the one implementation of atomic writes (temporary file, fsync, rename)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from sagin.atomic import TMP_INFIX, copy_atomic, save_atomic, write_json_atomic, write_text_atomic


def test_text_json_and_copy_replace_the_target_and_leave_no_temporary_file(tmp_path):
    t = write_text_atomic(tmp_path / "a" / "config.yaml", "x: 1\n")  # folders created
    assert t.read_text() == "x: 1\n"
    write_text_atomic(t, "x: 2\n")
    assert t.read_text() == "x: 2\n"
    j = write_json_atomic(tmp_path / "done.json", {"wall_s": 1.5, "path": Path("p")})
    assert json.loads(j.read_text()) == {"wall_s": 1.5, "path": "p"}
    c = copy_atomic(j, tmp_path / "b" / "done.json")
    assert c.read_bytes() == j.read_bytes()
    assert not [p for p in tmp_path.rglob("*") if TMP_INFIX in p.name]


def test_a_failed_write_keeps_the_old_file(tmp_path):
    target = write_text_atomic(tmp_path / "run.json", "old")

    def dies(p: Path) -> None:
        p.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        save_atomic(target, dies)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]


def test_unique_temporary_names_per_writer(tmp_path):
    """Two writers of the same file (two processes building one map) never share a temporary
    file: the name carries the process id and a random token."""
    seen: list[str] = []
    for _ in range(2):
        save_atomic(tmp_path / "map.npz", lambda p: (seen.append(p.name), p.write_bytes(b"m")))
    assert seen == ["map.tmp.npz", "map.tmp.npz"]
    seen.clear()
    for _ in range(2):
        save_atomic(
            tmp_path / "map.npz", lambda p: (seen.append(p.name), p.write_bytes(b"m")), unique=True
        )
    assert len(set(seen)) == 2 and all(n.startswith(f"map.{os.getpid()}-") for n in seen)
    assert all(n.endswith(".tmp.npz") for n in seen)


def test_a_full_disk_raises_a_write_error_naming_the_target(tmp_path):
    import errno

    from sagin.atomic import WriteError

    target = write_text_atomic(tmp_path / "latest.zip", "old")

    def full(p: Path) -> None:
        p.write_text("ha")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(WriteError) as info:
        save_atomic(target, full)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert target.read_text() == "old"
