def test_atomic_write_leaves_no_temp_and_normal_permissions(tmp_path):
    import os

    from dualarm.io import write_json

    path = write_json(tmp_path / "a" / "m.json", {"x": float("nan"), "y": [1.0]})
    assert path.read_text().strip().startswith("{")
    assert '"x": null' in path.read_text()
    assert sorted(p.name for p in path.parent.iterdir()) == ["m.json"]
    umask = os.umask(0)
    os.umask(umask)
    assert (path.stat().st_mode & 0o777) == (0o666 & ~umask)



def test_umask_is_read_without_setting_it(tmp_path, monkeypatch):
    """No atomic write changes the process umask (a thread's file would get mode 0666)."""
    import os
    import stat

    import pyarrow as pa
    import pytest

    from dualarm import io
    from dualarm.sweep.store import write_table

    if io._proc_umask() is None:
        pytest.skip("no Umask: line in /proc/self/status on this system")
    real_umask = os.umask
    old = real_umask(0o027)
    calls = []
    try:
        monkeypatch.setattr(io.os, "umask", lambda m: calls.append(m) or 0)
        assert io.current_umask() == 0o027  # follows a change made after import
        paths = [io.write_bytes(tmp_path / "b.bin", b"\x00\x01"),
                 io.write_text(tmp_path / "t.txt", "x\n"),
                 io.write_json(tmp_path / "j.json", {"a": 1}),
                 write_table(tmp_path / "c" / "t.parquet", pa.table({"a": [1, 2]}))]
    finally:
        real_umask(old)
    assert calls == []
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    for p in paths:
        assert stat.S_IMODE(p.stat().st_mode) == 0o640, p
    assert list(tmp_path.rglob(".*")) == []  # no temporary left


def test_umask_fallback_round_trip_happens_once(monkeypatch):
    """Without /proc: set to 0o077 (never 0) and back, once, then the cached value."""
    import os

    from dualarm import io

    real_umask = os.umask
    real = real_umask(0o022)
    real_umask(real)
    calls = []

    def spy(m):
        calls.append(m)
        return real_umask(m)

    monkeypatch.setattr(io, "_proc_umask", lambda: None)
    monkeypatch.setattr(io, "_umask_cache", [])
    monkeypatch.setattr(io.os, "umask", spy)
    assert io.current_umask() == real
    assert io.current_umask() == real
    assert calls == [0o077, real]
