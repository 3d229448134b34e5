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
