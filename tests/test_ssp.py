"""fmus/build/AfcaflArm.ssp (SSP 1.0): its schema, its content, our reader (afcafl run
--ssp), libcosim on the archive as shipped against the master's loose Jacobi run, FMPy's
simulate_ssp, and a parameter set naming a missing variable."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from controller.modes import MODES
from harness.engine import libcosim
from harness.engine.ssp import NS, SspError, read_ssp
from harness.experiment.runner import (arm_connections, run_scenario, run_ssp,
                                       source_connections)
from harness.experiment.scenario import Scenario
from harness.studies import ssp as ssp_build

SSP = ssp_build.SSP_FILE
COMPONENTS = ("plant", "controller", "reference", "disturbance")


def _schema_dir() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "ssp" / "schema"


# --- the archive --------------------------------------------------------------------------

def test_ssd_and_every_ssv_validate_against_the_ssp_1_0_schemas():
    from lxml import etree
    folder = _schema_dir()
    assert (folder / "SystemStructureDescription.xsd").exists(), "fmpy ships no SSP schema"
    ssd = etree.XMLSchema(file=str(folder / "SystemStructureDescription.xsd"))
    ssv = etree.XMLSchema(file=str(folder / "SystemStructureParameterValues.xsd"))
    with zipfile.ZipFile(SSP) as z:
        doc = etree.fromstring(z.read("SystemStructure.ssd"))
        assert ssd.validate(doc), list(ssd.error_log)
        sets = [n for n in z.namelist() if n.endswith(".ssv")]
        assert len(sets) == 16 * 4
        for n in sets:
            assert ssv.validate(etree.fromstring(z.read(n))), (n, list(ssv.error_log))
    # a broken one is caught: the schema check can fail
    bad = etree.fromstring(z_read("SystemStructure.ssd").replace(b'version="1.0"', b'version="x"', 1))
    assert not ssd.validate(bad)


def z_read(name: str) -> bytes:
    with zipfile.ZipFile(SSP) as z:
        return z.read(name)


def test_content_components_connections_units_experiment_sets():
    from xml.etree import ElementTree as ET
    root = ET.fromstring(z_read("SystemStructure.ssd"))
    system = root.find("ssd:System", NS)
    comps = system.findall("ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in comps] == list(COMPONENTS)
    names = zipfile.ZipFile(SSP).namelist()
    for c in comps:
        assert c.get("source").startswith("resources/") and c.get("source") in names
        bound = c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        assert [b.get("source") for b in bound] == [
            f"resources/parameters/{ssp_build.DEFAULT_SET}/{c.get('name')}.ssv"]
    got = {(c.get("startElement") + "." + c.get("startConnector"),
            c.get("endElement") + "." + c.get("endConnector"))
           for c in system.findall("ssd:Connections/ssd:Connection", NS)}
    assert got == {(c.source, c.target) for c in arm_connections() + source_connections()}
    units = {u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)}
    for c in comps:
        for k in c.findall("ssd:Connectors/ssd:Connector", NS):
            real = k.find("ssc:Real", NS)
            assert real is not None and real.get("unit") in units, (c.get("name"), k.get("name"))
    exp = root.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == math.pi
    expected = {f"{d}-{m.label}" for d in ("none", "torque", "pulse", "spring") for m in MODES}
    assert {n.split("/")[2] for n in names if n.endswith(".ssv")} == expected


def test_default_is_the_full_fuzzy_in_without_disturbance(tmp_path):
    system = read_ssp(SSP, tmp_path)
    p = {c.name: c.parameters for c in system.components}
    assert system.parameter_set == ssp_build.DEFAULT_SET == "none-afcafl_full"
    assert p["controller"]["mode"] == [m.value for m in MODES if m.label == "afcafl_full"][0]
    assert p["disturbance"]["kind"] == 1 and "step_s" not in p["disturbance"]


def test_the_ssd_carries_the_communication_step_for_omsimulator_and_libcosim(tmp_path):
    """The System's vendor annotations in the forms the two tools read (OMSimulator's command
    line refuses an SSD without its own), and our reader takes the step from them."""
    from xml.etree import ElementTree as ET
    system = ET.fromstring(z_read("SystemStructure.ssd")).find("ssd:System", NS)
    annotations = system.findall("ssd:Annotations/ssc:Annotation", NS)
    assert [a.get("type") for a in annotations] == ["org.openmodelica",
                                                    "org.open-simulation-platform"]
    oms, osp = ("{%s}" % ssp_build.VENDOR_NS[p] for p in ("oms", "osp"))
    fixed = annotations[0].find(f"{oms}Annotations/{oms}SimulationInformation/"
                                f"{oms}FixedStepMaster")
    assert fixed.get("description") == "oms-ma" and float(fixed.get("stepSize")) == 1e-4
    fixed = annotations[1].find(f"{osp}SimulationInformation/{osp}FixedStepMaster")
    assert float(fixed.get("stepSize")) == 1e-4
    assert read_ssp(SSP, tmp_path).step_s == 1e-4
    # the raw text: the prefixes both tools match literally (pugixml, Boost's ptree)
    text = z_read("SystemStructure.ssd").decode()
    assert "<oms:FixedStepMaster" in text and "<osp:FixedStepMaster" in text


def test_our_reader_takes_the_annotated_step_and_refuses_a_bad_one(tmp_path):
    original = z_read("SystemStructure.ssd")
    for text, expect in ((original.replace(b'stepSize="0.0001"', b'stepSize="0.002"', 1), 2e-3),
                         (original.replace(b'stepSize="0.0001"', b'stepSize="-1"', 1),
                          "stepSize = -1 must be positive"),
                         (original.replace(b'stepSize="0.0001"', b'stepSize="soon"', 1),
                          "stepSize = 'soon' is not a number")):
        archive = tmp_path / "a.ssp"
        with zipfile.ZipFile(SSP) as src, zipfile.ZipFile(archive, "w") as out:
            for item in src.infolist():
                out.writestr(item, text if item.filename == "SystemStructure.ssd"
                             else src.read(item.filename))
        if isinstance(expect, float):
            assert read_ssp(archive, tmp_path / "x").step_s == expect
            _, summary, _ = run_ssp(archive, t_end_s=0.01)  # afcafl run --ssp without --step
            assert summary.step_s == expect and summary.steps == 5
        else:
            with pytest.raises(SspError, match=expect):
                read_ssp(archive, tmp_path / "y")


# --- our reader ---------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name,kind", [("spring-afcafl_full", "spring"),
                                       ("torque-afcafl_full", "torque")])
def test_master_on_the_ssp_is_the_scenario(name, kind):
    """The archive's set run as the scenario runs (its sources coupled as sources): the
    standalone FMUs give the Python FMUs' scenario to 1e-12."""
    result, summary, _ = run_ssp(SSP, name, t_end_s=0.05, as_sources=True)
    scenario = Scenario(disturbance=kind, disturbance_params=dict(
        {"torque": {"torque_nm": [100.0] * 3}, "spring": {}}[kind]), mode="afcafl_full",
        coupling="loose", jacobi=True, t_end_s=0.05)
    ref, ref_summary = run_scenario(scenario)
    for n in ("plant.x", "plant.y", "controller.I[1]", "plant.F_tip[1]", "plant.tau_d[1]"):
        scale = max(1.0, float(np.max(np.abs(ref.data[n]))))
        assert float(np.max(np.abs(result.data[n] - ref.data[n]))) <= 1e-12 * scale, n
    assert summary.max_error_mm == pytest.approx(ref_summary.max_error_mm, rel=1e-12)


def _with_extra_parameter(tmp_path) -> Path:
    """The archive with `Kq` (no such variable) added to the default set's controller file."""
    out = tmp_path / "bad.ssp"
    member = f"resources/parameters/{ssp_build.DEFAULT_SET}/controller.ssv"
    with zipfile.ZipFile(SSP) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == member:
                data = data.replace(b"<ssv:Parameters>", b'<ssv:Parameters>\n    <ssv:Parameter '
                                    b'name="Kq"><ssv:Real value="1.0" /></ssv:Parameter>', 1)
            dst.writestr(item, data)
    return out


def test_missing_variable_is_an_error_before_the_first_step(tmp_path):
    bad = _with_extra_parameter(tmp_path)
    with pytest.raises(SspError, match=r"parameter set 'none-afcafl_full' \(resources/"
                       r"parameters/none-afcafl_full/controller.ssv\), component "
                       r"'controller': AfcaflController.fmu has no variable 'Kq'"):
        run_ssp(bad, t_end_s=0.01)
    with pytest.raises(SspError, match="no parameter set 'nope'; it has none-afc_model"):
        run_ssp(SSP, "nope", t_end_s=0.01)


@pytest.mark.slow
def test_cli_run_ssp(tmp_path):
    env = dict(os.environ)
    p = subprocess.run([sys.executable, "-m", "harness.cli", "run", "--ssp", str(SSP),
                        "--parameter-set", "pulse-afcafl_full", "--t-end", "0.01", "--out",
                        str(tmp_path), "--quiet"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr
    assert '"scenario": "pulse-afcafl_full"' in p.stdout and '"diverged": false' in p.stdout
    assert (tmp_path / "ssp-pulse-afcafl_full" / "result.csv").is_file()  # as a scenario's
    p = subprocess.run([sys.executable, "-m", "harness.cli", "run", "--ssp",
                        str(_with_extra_parameter(tmp_path)), "--t-end", "0.01"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode != 0 and "has no variable 'Kq'" in p.stderr


# --- libcosim -------------------------------------------------------------------------------

def _libcosim(ssp: Path, n: int, every: int = 10):
    """libcosim on the archive as shipped (harness/engine/libcosim.py): its answer (ok, mode),
    the rows (k, x, y, x_ref, y_ref) every ``every`` steps, and its log."""
    pytest.importorskip("libcosimpy")
    out = libcosim.ssp(str(ssp), 1e-4, n, ["plant.x", "plant.y", "reference.x_ref",
                                           "reference.y_ref"], every=every,
                       integers=["controller.mode"])
    out["mode"] = out["integers"][0] if out["integers"] else None
    return out, np.array(out["rows"]), out["log"]


def _compare(rows, result):
    """Tip difference (m) at libcosim's points (k = every 10th step, k >= 10; libcosim's
    observer has no values before its first step) and the two max tracking errors."""
    d = result.data
    k = rows[:, 0].astype(int) // 10          # the master records every 10th point
    tip = np.hypot(d["plant.x"][k] - rows[:, 1], d["plant.y"][k] - rows[:, 2])
    err_lc = np.hypot(rows[:, 1] - rows[:, 3], rows[:, 2] - rows[:, 4])
    err_m = np.hypot(d["plant.x"][k] - d["controller.x_ref"][k],
                     d["plant.y"][k] - d["controller.y_ref"][k])
    return float(tip.max()), float(err_m.max()), float(err_lc.max())


@pytest.mark.slow
def test_libcosim_runs_the_ssp_as_shipped_as_the_master_does(capsys):
    """libcosim (from_ssp_file on the archive, its bound default set) over the whole 0 to pi s
    against the master's loose Jacobi run of the same archive. libcosim initializes with 5
    Jacobi passes (measured: with 5 the runs agree to rounding, with 1 they do not), so the
    master's run with initial_passes=5 is libcosim's; with the master's own single pass the
    difference is the initial current (a start transient) and is reported."""
    n = int(round(math.pi / 1e-4))
    out, rows, _ = _libcosim(SSP, n)
    assert out["ok"] and out["mode"] == 3 and len(rows) == n // 10
    same, _, _ = run_ssp(SSP, initial_passes=5)
    own, own_summary, _ = run_ssp(SSP)
    assert not same.diverged and not own.diverged
    tip5, err5, err_lc = _compare(rows, same)
    tip1, err1, _ = _compare(rows, own)
    assert abs(err5 - err_lc) <= 1e-6 * err_lc and tip5 <= 1e-6 * err_lc
    with capsys.disabled():
        print(f"\nlibcosim vs master (loose Jacobi, 0.1 ms, 0..pi s, {ssp_build.DEFAULT_SET}): "
              f"max tip error {err_lc * 1e3:.6g} mm (libcosim), {err5 * 1e3:.6g} mm (master, "
              f"5 initial passes: rel {abs(err5 - err_lc) / err_lc:.2g}, tip diff "
              f"{tip5:.2g} m), {err1 * 1e3:.6g} mm (master, 1 pass: rel "
              f"{abs(err1 - err_lc) / err_lc:.2g}, tip diff {tip1:.2g} m)")


@pytest.mark.slow
def test_libcosim_spring_lags_one_step_behind_the_master_source(tmp_path, capsys):
    """The spring reads the tip: in libcosim's Jacobi step its force comes from the tip of the
    point before (the disturbance FMU's input is set after the step), the master's spring
    source reads the tip of the point itself. Measured here over 0.3 s."""
    ssp = ssp_build.build(tmp_path / "spring.ssp", default="spring-afcafl_full")
    n = 3000
    out, rows, _ = _libcosim(ssp, n)
    assert out["ok"]
    pure, _, _ = run_ssp(ssp, t_end_s=n * 1e-4, initial_passes=5)
    as_source, _, _ = run_ssp(ssp, t_end_s=n * 1e-4, initial_passes=5, as_sources=True)
    tip_pure, _, err_lc = _compare(rows, pure)
    tip_src, err_src, _ = _compare(rows, as_source)
    assert tip_pure <= 1e-6 * err_lc      # libcosim is the pure Jacobi run
    assert tip_src > 1e-6 * err_lc        # not the run with the spring as a source
    with capsys.disabled():
        print(f"\nspring, libcosim vs master with the spring as a source: tip diff "
              f"{tip_src:.3g} m, max error {err_lc * 1e3:.6g} vs {err_src * 1e3:.6g} mm; vs "
              f"the pure Jacobi run: tip diff {tip_pure:.2g} m")


def test_libcosim_warns_and_ignores_a_missing_variable(tmp_path):
    """What libcosim does with a set naming a missing variable: one warning line, the run goes
    on with the other values (SSP 1.0 says such names are ignored)."""
    out, rows, log = _libcosim(_with_extra_parameter(tmp_path), 100)
    assert out["ok"] and out["mode"] == 3
    assert "No such variable: controller:Kq" in log, log[-2000:]


# --- FMPy's simulate_ssp --------------------------------------------------------------------

def fmpy_parameter_set(ssp: Path, name: str):
    """FMPy's simulate_ssp applies no binding of the archive: a ParameterSet of hierarchical
    names (component.variable) from the set's component files."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssv
    out = ParameterSet(name=name)
    for comp in COMPONENTS:
        for p in read_ssv(str(ssp), resource=ssp_build.set_file(name, comp)).parameters:
            q = Parameter(name=f"{comp}.{p.name}")
            q.type, q.value = p.type, p.value
            out.parameters.append(q)
    return out


@pytest.mark.slow
def test_fmpy_simulate_ssp_starts_every_connector_at_zero(capsys):
    """simulate_ssp sets every input from its connector before each step, and every
    connector starts at 0.0 (no initial exchange): the first step's controller sees q = 0
    and a reference at the origin. Measured against the master's run of the archive."""
    from fmpy.ssp.simulation import simulate_ssp
    t_end = 0.3
    r = simulate_ssp(str(SSP), stop_time=t_end, step_size=1e-4,
                     parameter_set=fmpy_parameter_set(SSP, ssp_build.DEFAULT_SET))
    master, _, _ = run_ssp(SSP, t_end_s=t_end)
    d = master.data
    # FMPy's row i holds the values after the step from its time: the master's point i + 1
    k = np.arange(9, len(r), 10)
    m = (k + 1) // 10
    tip = np.hypot(r["plant.x"][k] - d["plant.x"][m], r["plant.y"][k] - d["plant.y"][m])
    err_f = np.hypot(r["plant.x"] - r["controller.x_ref"], r["plant.y"] - r["controller.y_ref"])
    err_m = np.hypot(d["plant.x"] - d["controller.x_ref"], d["plant.y"] - d["controller.y_ref"])
    assert np.all(np.isfinite(err_f))
    first_current = r["controller.I[1]"][0]      # from the zero measurement and reference
    assert r["plant.x"][0] != d["plant.x"][1]    # the zero start changes the first step
    with capsys.disabled():
        print(f"\nFMPy simulate_ssp vs master ({t_end} s): first current I[1] "
              f"{first_current:.4g} A, tip diff after 1 ms {tip[0]:.3g} m, max {tip.max():.3g} "
              f"m, at {t_end} s {tip[-1]:.3g} m; max tracking error {err_f.max() * 1e3:.4g} mm "
              f"(FMPy) vs {err_m.max() * 1e3:.4g} mm (master)")
