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


def test_the_closed_loop_kernels_count_no_references_and_the_batch_kernel_does():
    """The per-tick kernels allocate nothing and so are compiled without numba's reference counting (it
    cost about 40 % of a tick); the parallel batch kernel allocates its vehicles' state and counts."""
    from sitl.model import dynamics, failures, sensors
    from sitl.sim import tick

    for per_tick in (tick.closed_loop_step, tick.autopilot_step, dynamics.rk4_step, failures.sensor_monitor,
                     sensors.fill_normal):
        assert per_tick.targetoptions["_nrt"] is False, per_tick
    assert tick.run_kernel.targetoptions["_nrt"] is True
