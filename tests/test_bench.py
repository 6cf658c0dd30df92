"""The benchmark functions run and report every figure (no timed assertions: speed is
measured by `afcafl bench`, not by the tests)."""
import math
import shutil

import pytest

from harness.studies import bench


@pytest.mark.slow
def test_closed_loop_reports_every_case_and_paired_ratios():
    r = bench.closed_loop(t_end_s=0.005, repeats=2)
    assert r["steps"] == 50
    for case in ("strong", "loose", "direct", "direct_strong", "direct_python"):
        s = r["us_per_step"][case]
        assert 0 < s["min"] <= s["median"] <= s["max"] and math.isfinite(s["max"])
        assert r["rtf"][case] > 0
    for key in ("strong_over_direct", "strong_over_direct_strong", "loose_over_direct",
                "kernels_speedup"):
        q = r["ratios"][key]
        assert q["min"] <= q["median"] == r[key] <= q["max"] and q["min"] > 0
    assert set(r["setup_ms"]) == {"strong", "loose", "strong_python_loop", "loose_python_loop"}
    for case in ("strong", "loose"):  # the C loop's figures beside the Python loop's
        assert r[f"{case}_python_loop_over_c_loop"] > 0


@pytest.mark.slow
def test_the_flavours_cases_have_the_c_loop_the_python_loop_and_the_arm_alone(
        standalone_build):
    r = bench.closed_loop(t_end_s=0.003, repeats=1, fmu_dir=standalone_build,
                          flavours=("python", "standalone"))
    for case in ("standalone_loose", "standalone_loose_python_loop", "standalone_strong",
                 "standalone_strong_python_loop", "arm_alone", "c_direct"):
        assert 0 < r["us_per_step"][case]["median"] < math.inf
    for key in ("standalone_loose_over_c_direct", "standalone_loose_python_loop_over_c_direct",
                "loose_over_standalone_loose",
                "loose_python_loop_over_standalone_loose_python_loop",
                "standalone_strong_over_arm_alone", "standalone_strong_python_loop_over_arm_alone",
                "standalone_loose_python_loop_over_c_loop"):
        assert r[key] > 0, key


def test_plant_step_reports_the_three_ways_to_step():
    p = bench.plant_step(steps=5, repeats=2)
    for key in ("plant_fmu_step_us", "plant_stepper_step_us", "plant_library_step_us"):
        assert 0 < p[key]["median"] < math.inf
    assert p["plant_fmu_over_library"] > 0 and p["plant_stepper_over_library"] > 0


def test_loop_sections_cover_every_part_of_a_step():
    parts = bench.loop_sections(t_end_s=0.005, repeats=1)
    assert {"doStep plant", "doStep controller", "pass: the reference source",
            "pass: plant's inputs set from what feeds them", "monitor (read and update)",
            "(c) the direct loop, whole step"} <= set(parts)
    assert all(v > 0 for k, v in parts.items() if k != "the rest of the loop")


def test_the_bench_command_prints_and_writes_its_figures(tmp_path, monkeypatch, capsys):
    """`afcafl bench` is harness.cli's arguments over the benchmark module's report."""
    import json

    from harness import cli
    monkeypatch.chdir(tmp_path)
    assert cli.main(["bench", "--plant"]) == 0
    assert "plant, one 1 ms step" in capsys.readouterr().out
    figures = json.loads((tmp_path / "results" / "bench.json").read_text())
    assert figures["plant_stepper_step_1ms_us"] > 0


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_instructions_per_step_are_counted_inside_the_loop_and_inside_the_fmus_apart(
        standalone_build):
    # one test: its runs under callgrind (one process) are counted once for both claims
    r = bench.instructions(cases=("pair",), steps=(5, 15), fmu_dir=standalone_build)
    # a step of the pair evaluates the full fuzzy IN once (tens of thousands of instructions);
    # the initialization outside the loop is not counted, and cancels between the two runs
    assert 10_000 < r["pair"] < 200_000, r
    counts, longer = bench.master_pair_counts((5, 15), standalone_build)
    # the two runs of one process are counted apart: the longer one three times the steps
    assert 2.5 * counts["total"] < longer["total"] < 3.5 * counts["total"], (counts, longer)
    # nearly all of a step is the FMUs' doStep, get and set (the full fuzzy IN evaluated);
    # a parse that missed them (0) or counted them twice (> total) fails
    assert 0.5 * counts["total"] < counts["in_fmus"] < counts["total"], counts


@pytest.mark.parametrize("walls, workers, path", [
    ([1.0, 2.0, 3.0], 1, 6.0),
    ([3.0, 1.0, 1.0, 1.0], 2, 3.0),  # the short runs go to the worker left free
    ([2.0, 2.0, 2.0], 2, 4.0),
    ([1.0, 1.0, 4.0], 2, 5.0),  # started in their order: the long one last waits for a worker
])
def test_the_runs_critical_path_is_their_schedule_on_the_workers(walls, workers, path):
    assert bench.critical_path_s(walls, workers) == path


def test_the_ratios_measured_are_printed_beside_the_previous_ones(tmp_path):
    path = tmp_path / "bench.json"
    assert bench.beside_previous({"ratio_a": 2.0}, path) == []  # nothing measured before
    path.write_text('{"ratio_a": 3.0, "us_per_step_x": 9.0, "machine": {"measured_at": "then"}}')
    lines = bench.beside_previous({"ratio_a": 2.0, "us_per_step_x": 1.0, "ratio_new": 1.0},
                                  path)
    assert lines == [f"beside {path} (measured then):", "  ratio_a: 2 (was 3)"]


@pytest.mark.slow
def test_the_c_direct_loop_leaves_no_folder_behind(tmp_path, monkeypatch):
    """Its library is compiled into a scratch folder and loaded: the folder goes (each process
    that ran it left one in /tmp)."""
    import tempfile

    from harness.studies import c_direct
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    lib = c_direct.library.__wrapped__()
    assert lib.cd_run and list(tmp_path.iterdir()) == []
