"""Our master on the FMI 3.0 FMUs (``--fmus fmi3``, fmus/build/fmi3/): the same element names
as the FMI 2.0 FMUs (``q[2]`` inside the array ``q``), whole arrays got and set, both stepping
loops (the C loop through fmi3GetFloat64 / fmi3SetFloat64 / fmi3DoStep, the Python loop
through FMPy's FMU3Slave) recording the standalone FMI 2.0 flavour's doubles bit for bit in
every campaign run (cut short), the source FMUs and both couplings, and the bad inputs."""
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from harness import cli
from harness.engine.fmu import (Instance, Instance3, InstancePool, elements, load,
                                open_instance)
from harness.engine.master import Component, Connection, Coupling, Master
from harness.experiment.flavours import FMU_FILES, RUN_FLAVOURS, flavour_dir
from harness.experiment.runner import (FMU_DIR, ORDER, RECORD, arm_components,
                                       arm_connections, build_master, run_tracked)
from harness.experiment.sources import DisturbanceSource, ReferenceSource
from harness.experiment.scenario import Scenario
from harness.studies.campaign import paper_scenarios

FMI3 = flavour_dir("fmi3")
STANDALONE = flavour_dir("standalone")
STEPS = 300  # a few hundred communication points: every run's start, pulses moved into them
LOOPS = ("c", "python")


@pytest.fixture(scope="module")
def fmi3_build(standalone_build):
    missing = [FMI3 / n for n in FMU_FILES + ("Trajectory.fmu", "Disturbance.fmu")
               if not (FMI3 / n).exists()]
    if missing:
        pytest.fail(f"{', '.join(map(str, missing))} not built: run `make fmus`")
    return FMI3


def _short(s: Scenario) -> Scenario:
    """The run cut to STEPS points, every point recorded, a pulse's first edge inside."""
    params = dict(s.disturbance_params)
    if s.disturbance == "pulse":
        params["first_s"] = 0.01
    return replace(s, t_end_s=STEPS * s.step_s, record_every=1, disturbance_params=params)


def _run(s: Scenario, loop: str):
    result, summary, track = run_tracked(s, loop=loop)
    assert result.loop == loop, result.why_python
    return result, summary


def _assert_bitwise(fmi3, fmi2):
    (r3, s3), (r2, s2) = fmi3, fmi2
    assert r3.data.dtype == r2.data.dtype and len(r3.data) > 1
    assert r3.data.tobytes() == r2.data.tobytes()  # every recorded value, bit for bit
    assert "fmi2" not in r3.reason  # a failure names the FMI 3.0 function that failed
    assert (r3.diverged, _as_fmi2(r3.reason), r3.steps, r3.loop_iterations,
            r3.residual_evaluations) == \
        (r2.diverged, r2.reason, r2.steps, r2.loop_iterations, r2.residual_evaluations)
    d3, d2 = s3.to_dict(), s2.to_dict()
    for key in ("wall_s", "fmus", "run_id", "loop"):
        d3.pop(key), d2.pop(key)
    d3["reason"] = _as_fmi2(d3["reason"])
    assert d3 == d2


#: the FMI 3.0 functions the master calls in a run, and the FMI 2.0 ones they stand for
FMI2_OF = {"fmi3GetFloat64": "fmi2GetReal", "fmi3SetFloat64": "fmi2SetReal",
           "fmi3DoStep": "fmi2DoStep"}


def _as_fmi2(reason: str) -> str:
    for fmi3, fmi2 in FMI2_OF.items():
        reason = reason.replace(fmi3, fmi2)
    return reason


CAMPAIGN = paper_scenarios(fmus="fmi3")[1]


@pytest.mark.parametrize("loop", LOOPS)
@pytest.mark.parametrize("number", range(len(CAMPAIGN)), ids=lambda i: CAMPAIGN[i].run_id)
def test_every_campaign_run_records_the_fmi2_doubles(number, loop, fmi3_build):
    s = _short(CAMPAIGN[number])
    fmi3 = _run(s, loop)
    fmi2 = _run(replace(s, fmus="standalone"), "c")
    _assert_bitwise(fmi3, fmi2)
    assert fmi3[1].fmus == "fmi3" and fmi3[1].loop == loop
    if s.disturbance != "none" and not fmi3[0].diverged:  # the disturbance acted in it
        load = [f"plant.tau_d[{i}]" for i in (1, 2, 3)] + ["plant.F_tip[1]", "plant.F_tip[2]"]
        assert any(np.any(fmi3[0].data[n] != 0) for n in load)


@pytest.mark.parametrize("coupling, jacobi", [("strong", False), ("loose", True),
                                              ("loose", False)])
def test_the_source_fmus_of_fmi3_give_the_fmi2_doubles(coupling, jacobi, fmi3_build):
    """sources = "fmu": the FMI 3.0 Trajectory and Disturbance in the loop."""
    s = Scenario(disturbance="spring", mode="afcafl", coupling=coupling, jacobi=jacobi,
                 step_s=1e-4, t_end_s=STEPS * 1e-4, fmus="fmi3", sources="fmu",
                 record_every=1)
    with build_master(s) as master:
        assert all(isinstance(i, Instance3) for i in master.instances.values())
        assert str(master.components["reference"].fmu).startswith(str(FMI3))
    for loop in LOOPS:
        _assert_bitwise(_run(s, loop), _run(replace(s, fmus="standalone"), "c"))


@pytest.mark.parametrize("coupling", ["strong", "loose"])
def test_elements_named_out_of_their_arrays_order(coupling, fmi3_build):
    """Connections and records listed backwards (q[3], q[2], q[1]): each element still gets
    its place in the whole array, in both loops."""
    s = _short(Scenario(disturbance="pulse", mode="afcafl_full", coupling=coupling))
    runs = {}
    for fmus, loop in (("standalone", "c"), ("fmi3", "c"), ("fmi3", "python")):
        master = Master(arm_components(replace(s, fmus=fmus)), arm_connections()[::-1],
                        [ReferenceSource(s.make_trajectory()),
                         DisturbanceSource(s.make_disturbance())],
                        Coupling(kind=coupling, order=ORDER[:1] + ORDER[2:]), loop=loop)
        with master:
            runs[fmus, loop] = master.run(s.step_s, s.t_end_s, RECORD[::-1])
        assert runs[fmus, loop].loop == loop
    reference = runs["standalone", "c"].data
    assert len(reference) == STEPS + 1
    for key in (("fmi3", "c"), ("fmi3", "python")):
        assert runs[key].data.tobytes() == reference.tobytes(), key


def test_noise_runs_the_python_loop_with_the_fmi2_doubles(fmi3_build):
    s = Scenario(mode="afc_model", coupling="loose", step_s=1e-4, t_end_s=STEPS * 1e-4,
                 fmus="fmi3", noise={"q": 1e-4, "tau": 1e-3}, record_every=1)
    result, summary, _ = run_tracked(s)
    assert result.loop == "python" and result.why_python == "the noise source has no native form"
    _assert_bitwise((result, summary), _run(replace(s, fmus="standalone"), "python"))


def test_reused_instances_give_the_doubles_of_new_ones(fmi3_build):
    """The campaign's workers reuse their instances (fmi3Reset) from run to run."""
    pool = InstancePool()
    try:
        for s in [_short(s) for s in CAMPAIGN[5:8]]:
            reused = run_tracked(s, pool=pool)[0]
            assert reused.data.tobytes() == run_tracked(s)[0].data.tobytes()
        assert sum(len(free) for free in pool._free.values()) == 2  # the same two, reused
    finally:
        pool.clear()


# --- the names, the arrays --------------------------------------------------------------------

@pytest.mark.parametrize("name", FMU_FILES + ("Trajectory.fmu", "Disturbance.fmu"))
def test_the_fmi3_fmus_have_the_fmi2_element_names(name, fmi3_build):
    fmi3, fmi2 = load(FMI3 / name), load(STANDALONE / name)
    assert fmi3.fmi3 and not fmi2.fmi3
    names3 = {n: v for n, v in fmi3.variables.items() if n != "time"}
    assert list(names3) == list(fmi2.variables)
    for n, v in fmi2.variables.items():
        e = names3[n]
        # FMI 2.0's Integer with choices is FMI 3.0's Enumeration (of its own type)
        kind = "Integer" if e.type == "Enumeration" else e.type
        assert (e.causality, e.variability, kind) == (v.causality, v.variability, v.type), n
        assert (e.start or "") == (v.start or ""), n  # an element's own start value
    deps3, deps2 = fmi3.direct_dependencies(), fmi2.direct_dependencies()
    assert deps3.keys() == deps2.keys()
    for out, inputs in deps2.items():  # FMI 3.0's per array: every element of a named one
        assert set(inputs) <= set(deps3[out]), out


def test_elements_are_named_and_placed_as_fmi2_names_them(fmi3_build):
    q = next(v for v in load(FMI3 / "ThreeLinkArm.fmu").model_description.modelVariables
             if v.name == "q0")
    assert [(e.name, e.index, e.valueReference, e.size) for e in elements(q)] == [
        (f"q0[{i + 1}]", i, q.valueReference, 3) for i in range(3)]
    assert [float(e.start) for e in elements(q)] == [float(x) for x in q.start.split()]


def test_gets_and_sets_of_elements_are_the_arrays_values(fmi3_build):
    with open_instance(FMI3 / "ThreeLinkArm.fmu", "plant") as plant:
        assert isinstance(plant, Instance3)
        plant.set({"q0[2]": 0.25})  # one element: the others keep their start values
        start = [float(e.start) for e in elements(plant.fmu.variable("q0[1]").variable)]
        plant.set({"q0[1]": -0.5})  # ... or the value given before
        plant.setup(0.0, 0.01)
        plant.enter_initialization()  # (FMI 3.0 reads no variable before)
        assert plant.get(["q0[3]", "q0[1]", "q0[2]"]) == [start[2], -0.5, 0.25]
        plant.exit_initialization()
        port = plant.port(["q[3]", "x", "q[1]"])  # q starts at q0
        assert port.get_list() == [start[2], plant.get("x")[0], -0.5]
        assert port.get().tolist() == port.get_list()


def test_each_instance_class_takes_its_fmi_version(fmi3_build):
    with pytest.raises(ValueError, match=r"ThreeLinkArm\.fmu is an FMI 3\.0 FMU: open it with "
                       "open_instance"):
        Instance(FMI3 / "ThreeLinkArm.fmu")
    with pytest.raises(ValueError, match=r"ThreeLinkArm\.fmu is an FMI 2\.0 FMU, not an FMI "
                       r"3\.0 one"):
        Instance3(STANDALONE / "ThreeLinkArm.fmu")
    with open_instance(STANDALONE / "ThreeLinkArm.fmu") as fmi2:
        assert type(fmi2) is Instance


def test_a_port_that_writes_part_of_an_array_is_refused(fmi3_build):
    with open_instance(FMI3 / "ThreeLinkArm.fmu", "plant") as plant:
        plant.port(["I[2]", "I[1]", "I[3]"], write=True)  # whole, in any order
        plant.port(["I[2]"])  # reading part of an array is fine
        with pytest.raises(ValueError, match=r"plant: FMI 3\.0 writes an array whole, and "
                           r"I\[1\], I\[3\] are not among I\[2\]"):
            plant.port(["I[2]"], write=True)
    plant = Component("plant", str(FMI3 / "ThreeLinkArm.fmu"))
    controller = Component("controller", str(FMI3 / "AfcaflController.fmu"))
    with pytest.raises(ValueError, match=r"I\[2\], I\[3\] are not among I\[1\]"):
        Master([plant, controller], [Connection("controller.I[1]", "plant.I[1]")])


def test_an_fmu_error_names_fmi3_do_step_in_both_loops(fmi3_build):
    s = Scenario(disturbance="pulse", mode="afc_model", coupling="loose", step_s=1e-4,
                 t_end_s=0.01, fmus="fmi3")
    reasons = []
    for loop in LOOPS:
        with build_master(s, loop=loop) as master:
            plant = master.components["plant"]
            master.components["plant"] = replace(plant, parameters={**plant.parameters,
                                                                    "max_substep": 1e-13})
            result = master.run(s.step_s, s.t_end_s, RECORD)
        assert result.loop == loop and result.diverged and result.steps == 1
        reasons.append((result.reason, result.diverged_at_s))
    assert reasons[0] == reasons[1]
    assert reasons[0][0].startswith("plant: fmi3DoStep returned discard: doStep rejected")


# --- the command line -------------------------------------------------------------------------

def test_fmi3_is_a_flavour_of_run_and_campaign(fmi3_build, tmp_path, capsys):
    assert "fmi3" in RUN_FLAVOURS
    rc = cli.main(["run", "--scenario", "torque", "--controller", "afcafl", "--t-end", "0.02",
                   "--fmus", "fmi3", "--out", str(tmp_path / "run"), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    text = (tmp_path / "run").rglob("run.json")
    assert any('"fmus": "fmi3"' in p.read_text() for p in text)


@pytest.mark.slow
def test_a_campaign_on_the_fmi3_fmus(fmi3_build, tmp_path, capsys):
    toml = tmp_path / "c.toml"
    toml.write_text('[defaults]\nt_end_s = 0.02\n[disturbances.torque]\nkind = "torque"\n'
                    'torque_nm = [100.0, 100.0, 100.0]\n[[controllers]]\nmode = "afcafl"\n'
                    'coupling = "strong"\n')
    rc = cli.main(["campaign", "--fmus", "fmi3", "--scenarios", str(toml), "--out",
                   str(tmp_path / "out"), "--workers", "1", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [(r["run_id"], r["fmus"], r["loop"], r["diverged"]) for r in summary["runs"]] == [
        ("torque-afcafl-strong-fmi3", "fmi3", "c", False)]


def test_fmi3_fmus_not_built_is_one_line_and_exit_2(tmp_path, capsys):
    for name in FMU_FILES:
        shutil.copy(FMU_DIR / name, tmp_path)
    rc = cli.main(["run", "--scenario", "none", "--controller", "pd", "--t-end", "0.001",
                   "--fmus", "fmi3", "--fmu-dir", str(tmp_path), "--out",
                   str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "fmi3/ThreeLinkArm.fmu is missing (the fmi3 FMUs): run `make fmus`" in err



def test_neither_libcosim_nor_fmpy_runs_an_ssp_of_fmi3_fmus(fmi3_build, tmp_path):
    """Why no FMI 3.0 SSP is shipped: no importer here runs one. The FMI 2.0 archive with
    its FMUs swapped for the FMI 3.0 ones: libcosim (0.11, through libcosimpy) loads FMI 1.0
    and 2.0 FMUs only, and FMPy's simulate_ssp instantiates every FMU as an FMI 2.0 one. A
    tool that starts to run it fails this test: then the archive is worth shipping."""
    import subprocess
    import sys
    import zipfile

    from harness.studies.ssp import SSP_FILE
    if not SSP_FILE.exists():
        pytest.fail(f"{SSP_FILE} is missing: run `make fmus`")
    swapped = tmp_path / "AfcaflArm-fmi3.ssp"
    fmi3 = flavour_dir("fmi3", FMU_DIR)
    with zipfile.ZipFile(SSP_FILE) as old, zipfile.ZipFile(swapped, "w") as new:
        for name in old.namelist():
            if name.startswith("resources/") and name.endswith(".fmu"):
                new.write(fmi3 / name.removeprefix("resources/"), name)
            else:
                new.writestr(name, old.read(name))
    code = ("from libcosimpy.CosimExecution import CosimExecution\n"
            "from libcosimpy import _internal\n"
            "try:\n"
            f"    CosimExecution.from_ssp_file({str(swapped)!r}, step_size=100000)\n"
            "    print('ran')\n"
            "except AssertionError:\n"
            "    print(_internal.get_last_error_message())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120).stdout
    assert "Unsupported FMI version for FMU" in out, out
    from fmpy.ssp.simulation import simulate_ssp
    with pytest.raises(Exception, match=r"Cannot find shared library .*binaries/linux64/"):
        simulate_ssp(str(swapped), stop_time=1e-3, step_size=1e-4)
