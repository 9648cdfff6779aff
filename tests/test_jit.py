from sitl.jit import PACKAGE_DIR, PackageSourceLocator, sources_digest


def test_the_cache_stamp_covers_every_source_of_every_subpackage(tmp_path):
    package = tmp_path / "pkg"
    (package / "model").mkdir(parents=True)
    (package / "a.py").write_text("X = 1\n")
    (package / "model" / "b.py").write_text("Y = 2\n")
    first = sources_digest(package)
    assert sources_digest(package) == first  # stable
    (package / "model" / "b.py").write_text("Y = 3\n")  # a constant a kernel elsewhere imports
    assert sources_digest(package) != first
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.py", "b.py", "model", "pkg"]  # nothing written


def test_kernels_of_the_package_use_the_package_locator_and_others_do_not():
    from sitl.model import dynamics

    kernel = dynamics.rk4_step
    locator = kernel._cache._impl._locator
    assert isinstance(locator, PackageSourceLocator)
    stamp = locator.get_source_stamp()
    assert stamp[1] == sources_digest(PACKAGE_DIR)
    assert PackageSourceLocator.from_function(test_kernels_of_the_package_use_the_package_locator_and_others_do_not,
                                              __file__) is None
