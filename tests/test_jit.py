from sitl.jit import STAMP_NAME, drop_stale_cache


def test_cache_is_emptied_when_any_source_changes(tmp_path):
    package, cache = tmp_path / "pkg", tmp_path / "pkg" / "__pycache__"
    package.mkdir()
    (package / "a.py").write_text("X = 1\n")
    (package / "b.py").write_text("Y = 2\n")
    assert drop_stale_cache(package, cache) is False  # first stamp, nothing cached yet
    (cache / "b.kernel-1.py311.nbi").write_text("index")
    (cache / "b.kernel-1.py311.1.nbc").write_text("code")
    assert drop_stale_cache(package, cache) is False  # sources unchanged: cache kept
    assert (cache / "b.kernel-1.py311.nbi").exists()
    (package / "a.py").write_text("X = 3\n")  # a constant another module's kernel imports
    assert drop_stale_cache(package, cache) is True
    assert not list(cache.glob("*.nb*"))
    assert (cache / STAMP_NAME).is_file()
