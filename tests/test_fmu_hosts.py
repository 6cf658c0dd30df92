"""The Python FMUs in the ways outside hosts use them (issue 11): estimator files inside the
FMU, isolation from the host's and other builds' modules, and the messages a host gets.
The runs in other processes (threads, memory, a fresh venv, another Python version, the
native host) are `afcafl check`'s, tests/test_check.py."""
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from controller.estimators import DIAGONAL_FILE, FULL_FILE
from controller.law import Mode
from harness.engine.fmu import FmuError, Instance, load

ROOT = Path(__file__).resolve().parent.parent
CTYPES_HOST = ROOT / "harness" / "conformance" / "ctypes_host.py"
SHIPPED = ROOT / "controller" / "data"


def _errors(inst) -> str:
    return "\n".join(m.text for m in inst.errors())


def _in_along_a_path(fmu, parameters):
    """IN (3 diagonal values) at 20 joint configurations around the start."""
    q0 = np.array([-0.098071, 0.836220, -0.359066])
    rows = []
    with Instance(fmu, "in") as c:
        c.initialize(parameters)
        for k in range(20):
            q = q0 + 0.02 * np.array([np.sin(k), np.cos(1.3 * k), np.sin(0.7 * k)])
            c.set(dict(zip(("q[1]", "q[2]", "q[3]"), q.tolist())))
            rows.append(c.get(["IN[1]", "IN[2]", "IN[3]"]))
    return np.array(rows)


@pytest.mark.parametrize("mode, name, path", [
    (Mode.AFCAFL, "fuzzy_diagonal", str(SHIPPED / "in_diagonal.fis")),
    (Mode.AFCAFL, "fuzzy_diagonal", "afcafl/controller/data/in_diagonal.fis"),  # relative
    (Mode.AFCAFL_FULL, "fuzzy_full", str(SHIPPED / "in_full.fis")),
    (Mode.AFCAFL_FULL, "fuzzy_full", "afcafl/controller/data/in_full.fuzzy.json"),
], ids=["diagonal .fis", "diagonal .fis relative", "full .fis", "full json relative"])
def test_estimator_files_load_inside_the_fmu_and_give_the_built_in_IN(controller_fmu, mode,
                                                                      name, path, tmp_path,
                                                                      monkeypatch):
    monkeypatch.chdir(tmp_path)  # a relative path is the FMU's resources', not the host's cwd
    built_in = _in_along_a_path(controller_fmu, {"mode": mode.value})
    from_file = _in_along_a_path(controller_fmu, {"mode": mode.value, name: path})
    np.testing.assert_allclose(from_file, built_in, rtol=1e-12, atol=0)


def test_a_bad_fis_is_one_line_naming_file_and_line(controller_fmu, tmp_path):
    bad = tmp_path / "bad.fis"
    text = (SHIPPED / "in_diagonal.fis").read_text().splitlines()
    line = next(i for i, t in enumerate(text) if t.startswith("NumInputs="))
    text[line] = "NumInputs=oops"
    bad.write_text("\n".join(text) + "\n")
    with Instance(controller_fmu, "bad") as c:
        c.setup()
        c.set({"fuzzy_diagonal": str(bad), "mode": Mode.AFCAFL.value})
        with pytest.raises(FmuError):
            c.enter_initialization()
        errors = [m.text for m in c.errors()]
    assert len(errors) == 1 and "\n" not in errors[0], errors
    assert "bad.fis" in errors[0] and f"line {line + 1}" in errors[0] and "NumInputs" in errors[0]


def test_a_percent_sign_reaches_hosts_that_do_not_format_undoubled(controller_fmu, tmp_path):
    missing = tmp_path / "100%s_missing.fis"
    with Instance(controller_fmu, "pct") as c:
        c.setup()
        c.set({"fuzzy_diagonal": str(missing), "mode": Mode.AFCAFL.value})
        with pytest.raises(FmuError):
            c.enter_initialization()
        text = _errors(c)
    assert "100\uff05s_missing.fis" in text and "%%" not in text and "%s" not in text


def test_estimator_files_are_read_only_by_the_modes_that_use_them(controller_fmu, tmp_path):
    nowhere = str(tmp_path / "nowhere.fis")
    for mode, unused in ((Mode.AFC_MODEL, ("fuzzy_diagonal", "fuzzy_full")),
                         (Mode.AFCAFL, ("fuzzy_full",)), (Mode.PD, ("fuzzy_full",)),
                         (Mode.AFCAFL_FULL, ("fuzzy_diagonal",))):
        with Instance(controller_fmu, "unused") as c:
            c.initialize({"mode": mode.value, **{name: nowhere for name in unused}})
            assert np.all(np.isfinite(c.get(["I[1]", "IN[1]"])))


def test_a_foreign_fmu_state_is_refused_with_a_message(plant_fmu, controller_fmu):
    with Instance(plant_fmu, "plant") as p, Instance(controller_fmu, "ctrl") as c:
        p.initialize()
        c.initialize()
        plant_state = p.get_state()
        with pytest.raises(FmuError) as e:
            c.set_state(plant_state)
        assert e.value.status == 3
        assert "belongs to another FMU" in _errors(c)
        import ctypes
        bogus = ctypes.c_void_p(ctypes.addressof(ctypes.create_string_buffer(64)))
        with pytest.raises(FmuError):
            c.set_state(bogus)
        assert "is not an FMU state" in _errors(c)
        p.free_state(plant_state)


def test_a_foreign_or_damaged_serialized_state_is_refused_with_a_message(plant_fmu,
                                                                         controller_fmu):
    """The layer's header of a serialized state names its FMU: another FMU's bytes are
    refused before the model reads them; bytes that are no state, with a message too."""
    with Instance(plant_fmu, "plant") as p, Instance(controller_fmu, "ctrl") as c:
        p.initialize()
        c.initialize()
        saved = p.get_state()
        data = p.serialize_state(saved)
        p.free_state(saved)
        plant_guid = load(plant_fmu).model_description.guid
        changed = data[:-3] + bytes([data[-3] ^ 1]) + data[-2:]  # in the model's JSON
        for inst, bad, text in (
                (c, data, f"fmi2DeSerializeFMUstate: the FMU state belongs to another FMU "
                          f"(ThreeLinkArm, GUID {plant_guid}), not to this one "
                          f"(AfcaflController, GUID "
                          f"{load(controller_fmu).model_description.guid})"),
                (p, data[:10], "fmi2DeSerializeFMUstate: 10 bytes are too few for a "
                               "serialized FMU state"),
                (p, bytes(len(data)), "fmi2DeSerializeFMUstate: the bytes are not a "
                                      "serialized FMU state"),
                (p, data[:-3], "fmi2DeSerializeFMUstate: the FMU state's lengths"),  # cut
                (p, changed, "fmi2DeSerializeFMUstate: the FMU state's checksum")):
            with pytest.raises(FmuError) as e:
                inst.deserialize_state(bad)
            assert e.value.status == 3 and len(e.value.messages) == 1, e.value.messages
            assert e.value.messages[0].text.startswith(text), e.value.messages[0].text
        restored = p.deserialize_state(data)  # the plant's own, intact: fine
        p.set_state(restored)
        p.free_state(restored)


def _extracted(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(into)
    return into


def _ctypes_host(python, folder, model, guid, uri=None):
    args = [str(python), str(CTYPES_HOST), str(folder), model, guid] + ([uri] if uri else [])
    p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    return json.loads(p.stdout.splitlines()[-1])


def test_empty_guid_and_non_file_uri_are_refused_with_a_message(plant_fmu, tmp_path):
    folder = _extracted(plant_fmu, tmp_path / "plant")
    guid = load(plant_fmu).model_description.guid
    out = _ctypes_host(sys.executable, folder, "ThreeLinkArm", "")
    assert not out["instantiated"] and "fmuGUID is empty" in out["messages"][0][1]
    out = _ctypes_host(sys.executable, folder, "ThreeLinkArm", guid,
                       "https://example.org/resources")
    assert not out["instantiated"] and "must be a file URI" in out["messages"][0][1]
    assert "https://example.org/resources" in out["messages"][0][1]
    out = _ctypes_host(sys.executable, folder, "ThreeLinkArm", guid)
    assert out["instantiated"] and not out["messages"]


def test_missing_module_message_names_the_build_python(plant_fmu, tmp_path):
    """A Python host without numpy (this Python's version, no packages): the message names
    the module, the interpreter and the Python the FMU was built with (not "?")."""
    base = Path(sys.base_prefix) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    bare = tmp_path / "bare"
    subprocess.run([str(base), "-m", "venv", "--without-pip", str(bare)], check=True)
    folder = _extracted(plant_fmu, tmp_path / "plant")
    out = _ctypes_host(bare / "bin" / "python", folder, "ThreeLinkArm",
                       load(plant_fmu).model_description.guid)
    text = out["messages"][0][1]
    assert not out["instantiated"] and "'numpy' is missing" in text
    assert str(bare) in text and f"built with Python {sys.version.split()[0]}" in text


@pytest.mark.slow
def test_builds_do_not_share_modules_and_extractions_of_one_build_do(plant_fmu, tmp_path):
    """Two extraction folders of one build: one set of modules; its modules never named
    like the host's packages."""
    copy = tmp_path / "copy.fmu"
    shutil.copy(plant_fmu, copy)
    script = f"""
import sys, fmpy
for path in ({str(plant_fmu)!r}, {str(copy)!r}, {str(plant_fmu)!r}):
    fmpy.simulate_fmu(path, stop_time=0.002, step_size=1e-3)
ours = sorted(k for k in sys.modules if k.startswith("_afcafl_fmu_ThreeLinkArm"))
print(len({{k.split(".")[0] for k in ours}}), "plant" in sys.modules, "fmus" in sys.modules)
"""
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert p.stdout.split() == ["1", "False", "False"], p.stdout + p.stderr
