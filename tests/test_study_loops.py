"""The paper-conditions study (harness/studies/paper_conditions.toml) gives the same rows
through the master's C loop as through its Python loop, the reference: a few of its runs,
cut short, compared value by value (the whole study is timed by `afcafl bench --study`)."""
import math

import pytest

from harness.engine import fmu as fmu_module
from harness.studies import bench
from harness.studies.sweep import run_spec

pytestmark = pytest.mark.skipif(not hasattr(fmu_module._fmi_calls, "loop_plan"),
                                reason="harness.engine._fmi_calls is not built")

#: runs 0, 85, 170 and 255: the disturbance innermost, 85 = 0b01010101 steps every binary axis
#: of the study (the loop variant, the step, the start, the IN's sampling, the Td filter, the
#: actuator lag) through both its levels and the disturbance through its four
STRIDE = 85
#: past the first pulse (0.40 s) and, at 1 ms, a few hundred steps of the lagged loop
T_END_S = 0.42


def test_the_subsets_cover_every_level_of_every_axis():
    study, specs = bench.study_subset(STRIDE)
    assert [s.index for s in specs] == [0, 85, 170, 255]
    for axis in study.axes:
        levels = {str(v) for v in dict(study.grid).get(axis, ())} or \
            {str(v[axis]) for v in study.variants if axis in v}
        assert {str(s.values[axis]) for s in specs} == levels, axis
    timed = bench.study_subset()[1]  # the bench's 16: each level of each binary axis 8 times
    assert len(timed) == 16
    for axis in study.axes:
        counts = {}
        for s in timed:
            counts[str(s.values[axis])] = counts.get(str(s.values[axis]), 0) + 1
        assert set(counts.values()) == ({4} if axis == "disturbance" else {8}), (axis, counts)


@pytest.mark.parametrize("flavour", [pytest.param("python", marks=pytest.mark.slow),
                                     "standalone"])
@pytest.mark.slow
def test_the_study_rows_are_the_same_through_both_loops(flavour, standalone_build):
    study, specs = bench.study_subset(STRIDE, flavour, T_END_S)
    for spec in specs:
        rows = {loop: run_spec(spec, standalone_build, study.metrics, loop=loop)
                for loop in ("c", "python")}
        assert rows["c"]["loop"] == "c" and rows["python"]["loop"] == "python"
        assert rows["c"]["error"] == "" and rows["python"]["error"] == "", rows
        c, py = ({k: v for k, v in r.items() if k not in bench.STUDY_TIMING_COLUMNS}
                 for r in rows.values())
        assert c == py, spec.index  # floats compared with ==: bit for bit
        assert isinstance(c["max_error_mm"], float) and math.isfinite(c["max_error_mm"])


def test_the_study_bench_times_both_loops_and_compares_them(standalone_build):
    r = bench.study_loops(stride=128, fmu_dir=standalone_build, fmus="standalone",
                          t_end_s=0.01)
    assert (r["runs"], r["of_runs"]) == (2, 256)
    assert r["mismatches"] == [] and r["loops"] == ["c", "python"]
    assert r["python_loop_s"] > 0 and r["c_loop_s"] > 0
    assert r["python_loop_over_c_loop"] == r["python_loop_s"] / r["c_loop_s"]

