"""`afcafl check`: the FMI conformance suite on the built FMUs passes in full."""
from harness.conformance.check import run_checks


def test_conformance_suite_passes(plant_fmu, controller_fmu):
    checks = run_checks(plant_fmu.parent, native_runs=10)
    for c in checks:
        print(c.line())
    failed = [c.line() for c in checks if not c.passed]
    assert not failed, "\n".join(failed)
    names = " ".join(c.name for c in checks)
    for part in ("fmpy validate", "call sequence", "bit for bit", "fmi2Reset", "interfere",
                 "cross-check", "native C host", "without numpy", "libcosim",
                 "4 threads at once, both FMUs", "memory flat", "only fmpy", "another version",
                 "interpreter gone", "shipped .fis"):
        assert part in names
