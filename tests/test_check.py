"""`afcafl check`: the FMI conformance suite on the built FMUs passes in full, on both
flavours (the Python FMUs and the standalone C ones)."""
import pytest

from harness.conformance.check import run_checks
from harness.experiment.flavours import flavour_dir

BOTH = ("fmpy validate", "call sequence", "bit for bit", "fmi2Reset", "interfere",
        "cross-check", "native C host", "libcosim", "4 threads at once, both FMUs",
        "memory flat", "only fmpy", "shipped .fis", "Compliance Checker")
PYTHON_ONLY = ("without numpy", "another version", "interpreter gone")
#: fewer repetitions than `afcafl check`'s (10 native runs, 200 FMPy runs), the suite's two
#: slowest parts: 50 runs of each FMU still fail a leak of 100 kB a run (the RSS grew by 0.09
#: MB over 50 runs of the Python FMUs and 0.25 of the standalone ones, of the 5 MB allowed;
#: the leak this check caught was 500 kB a run)
NATIVE_RUNS, MEMORY_RUNS = 5, 50


def _passes(checks):
    for c in checks:
        print(c.line())
    failed = [c.line() for c in checks if not c.passed]
    assert not failed, "\n".join(failed)
    return " ".join(c.name for c in checks)


@pytest.mark.slow
def test_conformance_suite_passes_on_the_python_fmus(plant_fmu, controller_fmu):
    names = _passes(run_checks(plant_fmu.parent, NATIVE_RUNS, memory_runs=MEMORY_RUNS))
    for part in BOTH + PYTHON_ONLY:
        assert part in names


@pytest.mark.slow
def test_conformance_suite_passes_on_the_standalone_fmus(standalone_build):
    names = _passes(run_checks(flavour_dir("standalone", standalone_build), NATIVE_RUNS,
                               memory_runs=MEMORY_RUNS))
    for part in BOTH:
        assert part in names
    for part in PYTHON_ONLY:  # there is no interpreter to check
        assert part not in names


def test_the_compliance_checker_check_reads_its_summary(tmp_path, plant_fmu, monkeypatch):
    # a stand-in for fmuCheck that reports what the real one prints: the check must fail on
    # a warning and pass on none (the real checker runs in `afcafl check` when it is built)
    from harness.conformance import hosts
    fake = tmp_path / "fmuCheck.linux64"
    for warnings, passed in ((0, True), (2, False)):
        fake.write_text("#!/bin/sh\nprintf 'FMU check summary:\\nFMU reported:\\n\\t0 warning(s) "
                        f"and error(s)\\nChecker reported:\\n\\t{warnings} Warning(s)\\n\\t0 "
                        "Error(s)\\n'\n")
        fake.chmod(0o755)
        monkeypatch.setenv(hosts.FMUCHECK_ENV, str(fake))
        c = hosts.compliance_checker(plant_fmu, tmp_path / "work")
        assert c.passed is passed and not c.skipped, c.line()
    monkeypatch.setenv(hosts.FMUCHECK_ENV, str(tmp_path / "absent"))
    assert hosts.compliance_checker(plant_fmu, tmp_path / "work").skipped
