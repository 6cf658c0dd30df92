"""The controller in plain C (controller/native/) held to its Python definition.

The C files are compiled here into one shared library (cc -O2 -ffp-contract=off, C99,
libc and libm only) and driven through ctypes:
- the law (law.c) against controller.law in all four modes, along the paper's circle and at
  200 random states, with the Td* filter and the IN sampler on and off: 1e-12 relative
  (measured: the same doubles);
- the .fis reader (fuzzy_system.c and the fuzzy_*.c behind it) against controller.fuzzy
  (fis.py, system.py): the same tables as controller.fuzzy.compiled._tables for the shipped
  files, the built-in systems and random systems, the same IN at 1000 random q, one-line
  errors naming file, line and field for bad files, and a .fuzzy.json refused with the line
  that says how to convert it (the conversion it names tested).
"""
from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.fuzzy import compiled as fuzzy_compiled
from controller.estimators import DIAGONAL_FILE, FULL_FILE, FuzzyInertia, ModelInertia
from controller.fuzzy.fis import read_fis
from controller.fuzzy import FuzzyFileError, load_system, save_system
from controller.fuzzy import CompiledEvaluator
from controller.law import ControllerConfig, ControllerState, Measurement, Mode, advance, control
from controller.rmac import PDGains
from controller.trajectory import Circle, Sample
from plant import ArmParameters
from plant.kinematics import augmented_jacobian, inverse_kinematics

# every test here needs the C library the module fixture compiles (make test-quick leaves them out)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "controller" / "native"
DATA = ROOT / "controller" / "data"
SHIPPED = [DATA / "in_diagonal.fis", DATA / "in_full.fis"]
SHIPPED_JSON = [DATA / "in_diagonal.fuzzy.json", DATA / "in_full.fuzzy.json"]
REL = 1e-12

# --- the library and its structures --------------------------------------------------------

SIZES_C = """
#include "law.h"
size_t t_sizeof(int which) {
    switch (which) {
    case 0: return sizeof(fz_system);     case 1: return sizeof(fzs_estimator);
    case 2: return sizeof(afc_config);    case 3: return sizeof(afc_state);
    case 4: return sizeof(afc_inputs);    case 5: return sizeof(afc_output);
    default: return sizeof(afc_controller);
    }
}
"""

c_ssize, c_double, c_int, c_void_p = ctypes.c_ssize_t, ctypes.c_double, ctypes.c_int, ctypes.c_void_p


class FzSystem(ctypes.Structure):
    _fields_ = [(n, c_ssize) for n in ("n_in", "n_out", "n_rules", "max_in_terms",
                                       "max_out_terms", "max_points")] + \
               [(n, c_void_p) for n in ("inputs", "outputs", "antecedent", "consequent",
                                        "weights")] + \
               [("ints", ctypes.POINTER(ctypes.c_int64)), ("reals", ctypes.POINTER(c_double)),
                ("n_ints", c_ssize), ("n_reals", c_ssize)]


class Estimator(ctypes.Structure):
    _fields_ = [("system", FzSystem), ("name", ctypes.c_char * 128), ("structure", c_int),
                ("order", c_int * 6), ("not_in_reason", ctypes.c_char * 512)]


class Config(ctypes.Structure):
    _fields_ = [("mode", c_int), ("Kp", c_double), ("Kd", c_double), ("Kt", c_double),
                ("l", c_double * 3), ("phi0", c_double), ("m", c_double * 3),
                ("m_payload", c_double), ("Td_filter", c_double), ("IN_scale", c_double),
                ("IN_sample_period", c_double), ("jacobian_min_det", c_double),
                ("jacobian_damping", c_double)]


class State(ctypes.Structure):
    _fields_ = [("has_td_filtered", c_int), ("td_filtered", c_double * 3),
                ("last_step", c_double), ("has_in_held", c_int), ("in_held", c_double * 6),
                ("next_sample", c_double)]


class Inputs(ctypes.Structure):
    _fields_ = [("v", c_double * 18)]


class Output(ctypes.Structure):
    _fields_ = [("current", c_double * 3), ("inertia", c_double * 6),
                ("td_estimate", c_double * 3), ("td_raw", c_double * 3),
                ("qdd_ref", c_double * 3), ("xdd_ref", c_double * 3),
                ("task_error", c_double * 3), ("det_ja", c_double), ("damped", c_int)]


class Controller(ctypes.Structure):
    _fields_ = [("config", Config), ("coeffs", c_double * 9), ("estimator", c_void_p),
                ("work", c_void_p)]


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed"
    out = tmp_path_factory.mktemp("controller_c")
    (out / "sizes.c").write_text(SIZES_C)
    so = out / "libafcafl_controller.so"
    sources = sorted(str(p) for p in NATIVE.glob("*.c"))
    subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror",
                    "-pedantic", "-fPIC", "-shared", f"-I{NATIVE}", *sources,
                    str(out / "sizes.c"), "-lm", "-o", str(so)], check=True,
                   capture_output=True, text=True)
    lib = ctypes.CDLL(str(so))
    lib.t_sizeof.restype = ctypes.c_size_t
    for f in ("fzs_read_file", "fzs_load_file"):
        getattr(lib, f).argtypes = [c_void_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.fzs_check_path.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.fzs_read_fis.argtypes = [
        c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_char_p,
        ctypes.c_size_t]
    lib.fzs_load_builtin.argtypes = [c_void_p, c_int, ctypes.c_char_p, ctypes.c_size_t]
    lib.fzs_inertia.argtypes = [c_void_p, c_void_p, c_void_p, c_void_p]
    lib.fzs_inertia.restype = None
    lib.fz_work_size.restype = ctypes.c_size_t
    lib.fz_work_size.argtypes = [c_void_p]
    lib.afc_controller_init.argtypes = [c_void_p, c_void_p, c_void_p, ctypes.c_char_p,
                                        ctypes.c_size_t]
    lib.afc_config_check.argtypes = [c_void_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.afc_control.argtypes = [c_void_p, c_void_p, c_double, c_void_p, c_void_p]
    lib.afc_advance.argtypes = [c_void_p, c_void_p, c_void_p, c_double, c_double]
    lib.afc_advance.restype = None
    lib.so_path = so
    return lib


@pytest.mark.slow
def test_library_is_plain_c_with_libc_and_libm_only(lib):
    for i, struct in enumerate((FzSystem, Estimator, Config, State, Inputs, Output, Controller)):
        assert lib.t_sizeof(i) == ctypes.sizeof(struct), struct.__name__
    readelf = shutil.which("readelf")
    if readelf:
        dynamic = subprocess.run([readelf, "-d", str(lib.so_path)], capture_output=True,
                                 text=True, check=True).stdout
        needed = set(re.findall(r"\(NEEDED\).*\[(.+)\]", dynamic))
        assert needed <= {"libc.so.6", "libm.so.6"}, needed
    for path in NATIVE.glob("*.[ch]"):
        assert "Python.h" not in path.read_text(), path


def test_builtin_source_is_up_to_date():
    check = subprocess.run([sys.executable, str(NATIVE / "gen_builtin.py"), "--check"],
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stderr


# --- readers ----------------------------------------------------------------------------------

def read_c(lib, path, load=False):
    """(estimator or None, error message) from the C reader."""
    est, err = Estimator(), ctypes.create_string_buffer(1024)
    rc = (lib.fzs_load_file if load else lib.fzs_read_file)(ctypes.byref(est),
                                                            str(path).encode(), err, 1024)
    return (est if rc == 0 else None), err.value.decode("utf-8", "replace")


def tables_of(est):
    s = est.system
    return (np.ctypeslib.as_array(s.ints, (s.n_ints,)).copy(),
            np.ctypeslib.as_array(s.reals, (s.n_reals,)).copy())


def c_inertia(lib, est, q, work):
    out = (c_double * 6)()
    lib.fzs_inertia(ctypes.byref(est), (c_double * 3)(*q), out, work)
    return tuple(out)


def relative_error(a, b):
    """max |a - b| / |b| over entries (entries where b == 0 must be equal)."""
    worst = 0.0
    for x, y in zip(a, b):
        if x == y:
            continue
        worst = max(worst, abs(x - y) / abs(y) if y != 0 else math.inf)
    return worst


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_files_give_the_python_readers_system(lib, path):
    est, err = read_c(lib, path, load=True)
    assert est is not None, err
    ints, reals = fuzzy_compiled._tables(load_system(path))
    c_ints, c_reals = tables_of(est)
    assert np.array_equal(c_ints, ints)
    assert np.array_equal(c_reals, reals)       # the same doubles, sample for sample
    python = FuzzyInertia(load_system(path))
    assert est.structure == {"diagonal": 3, "full": 6}[python.structure]
    work = ctypes.create_string_buffer(lib.fz_work_size(ctypes.byref(est.system)))
    rng = np.random.default_rng(3)
    lo = np.array([v.lo for v in python.system.inputs])
    hi = np.array([v.hi for v in python.system.inputs])
    span = hi - lo
    worst = 0.0
    for q in rng.uniform(lo - 0.1 * span, hi + 0.1 * span, size=(1000, 3)):
        worst = max(worst, relative_error(c_inertia(lib, est, q, work), python(q.tolist())))
    assert worst <= REL
    lib.fzs_free(ctypes.byref(est))


@pytest.mark.parametrize("structure, paths", [(3, (SHIPPED[0], SHIPPED_JSON[0])),
                                              (6, (SHIPPED[1], SHIPPED_JSON[1]))])
def test_builtin_systems_are_the_shipped_files(lib, structure, paths):
    est, err = Estimator(), ctypes.create_string_buffer(512)
    assert lib.fzs_load_builtin(ctypes.byref(est), structure, err, 512) == 0, err.value
    c_ints, c_reals = tables_of(est)
    for path in paths:                  # the .fis built in, and the same system as JSON
        ints, reals = fuzzy_compiled._tables(load_system(path))
        assert np.array_equal(c_ints, ints) and np.array_equal(c_reals, reals)
    assert est.structure == structure
    lib.fzs_free(ctypes.byref(est))


@pytest.mark.slow
def test_random_systems_read_as_python_reads_them(lib, tmp_path):
    """Random systems (trapmf, gaussmf, don't cares, weights, small universes) written as
    .fis: the C reader gives the Python reader's tables, or fails where it fails; evaluated
    at random inputs they agree to 1e-12."""
    from test_fuzzy import random_inputs, random_system, system_c
    rng = np.random.default_rng(21)
    systems = [system_c()] + [random_system(rng) for _ in range(60)]
    worst_table = worst_eval = 0.0
    for n, system in enumerate(systems):
        path = tmp_path / f"s{n}.fis"
        save_system(system, path)
        est, err = read_c(lib, path)
        try:
            ints, reals = fuzzy_compiled._tables(load_system(path))
        except FuzzyFileError as exc:       # e.g. a sampled output term not unimodal
            assert est is None and "not unimodal" in str(exc) and "not unimodal" in err
            continue
        assert est is not None, err
        c_ints, c_reals = tables_of(est)
        assert np.array_equal(c_ints, ints)
        if any(t.kind == "gaussmf" for v in system.inputs + system.outputs for t in v.terms):
            # numpy's exp (SIMD) and libm's differ in the last bit at some points: the
            # samples by an ulp, the slopes between them by more
            worst_table = max(worst_table, relative_error(c_reals, reals))
        else:
            assert np.array_equal(c_reals, reals)
        kernel = CompiledEvaluator(load_system(path))
        work = ctypes.create_string_buffer(lib.fz_work_size(ctypes.byref(est.system)))
        y = (c_double * est.system.n_out)()
        scale = [max(abs(v.lo), abs(v.hi)) for v in system.outputs]
        for x in random_inputs(system, 50, seed=n, outside=0.2):
            lib.fz_evaluate(ctypes.byref(est.system), (c_double * len(x))(*x), y, work)
            ref = kernel.evaluate(list(x))
            worst_eval = max(worst_eval, max(abs(a - b) / s for a, b, s in
                                             zip(y, ref, scale)))
        lib.fzs_free(ctypes.byref(est))
    print(f"random systems: tables with gaussmf {worst_table:.3g} relative, evaluations "
          f"{worst_eval:.3g} of the output range")
    assert worst_eval <= REL


# bad files: (old text, new text, message); the C message must be one line, start with the
# path and the line of the change, and say what the Python reader says
DIAG_FIS = SHIPPED[0].read_text()


def _python_message(path):
    try:
        load_system(path)
    except FuzzyFileError as exc:
        return str(exc)
    pytest.fail(f"the Python reader accepts {path}")


def _check_message(message, path, line, expected, python):
    """One line, the path, the line of the change, the field; the text Python's (which
    names no line for some .fis problems, and no column in a comment's JSON)."""
    assert "\n" not in message
    assert message.startswith(f"{path}: line {line}: "), (message, line)
    assert expected in message, (message, expected)
    strip = re.compile(r"^(.*?: )line \d+: ")
    text = strip.sub(r"\1", message)
    if "not valid JSON" in text:
        text = re.sub(r" \(column \d+\)$", "", text)
    assert strip.sub(r"\1", python) == text, (message, python)


BAD_FIS = [
    ("NumMFs=5", "NumMFs=five", "NumMFs must be an integer, got five"),
    ("MF1='VS':'trimf'", "MF1='VS':'sigmf'", "membership function type 'sigmf' is not supported"),
    ("Type='mamdani'", "Type='sugeno'", "Type='sugeno' is not supported"),
    ("AndMethod='min'", "AndMethod='prod'", "AndMethod='prod' is not supported"),
    ("NumInputs=3", "NumInputs=2", "NumInputs=2 but the text has 3 [InputN] sections"),
    ("Range=[-0.8307275205397554 0.16684268707180594]", "Range=[-0.83 x]",
     "Range must be numbers, got [-0.83 x]"),
    ("Range=[-0.8307275205397554 0.16684268707180594]", "Range=[0.5 0.1]",
     "[Input1]: input 'q1': range [0.5, 0.1] is empty"),
    ("MF1='VS':'trimf',[-1.0801200724426447", "MF1='VS':'trimf',[1.0801200724426447",
     "[Input1]: input 'q1' term 'VS': trimf parameters must satisfy a <= b <= c"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1 1, 4 1 3 (1) : 2", "rule 1: OR rules (connection 2)"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1 9, 4 1 3 (1) : 1", "rule 1: input 'q3' has no MF9 (NumMFs=5)"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1 1, 4 1 3 (1.5) : 1", "rule 1: weight must be in [0, 1], got 1.5"),
    ("1 1 1, 4 1 3 (1) : 1", "0 0 0, 4 1 3 (1) : 1", "rule 1: every input is don't care (0)"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1, 4 1 3 (1) : 1", "rule 1: 2 antecedent indices for 3 inputs"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1 1 4 1 3 (1) : 1", "rule 1: expected 'antecedents, consequents"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1 1, 4 1 3 (x) : 1", "rule 1: weight 'x' is not a number"),
    ("1 1 1, 4 1 3 (1) : 1", "1 1 1, 4 1 -3 (1) : 1", "rule 1: negated term -3 of output 'IN3'"),
    ("MF1='VS':'trimf',[-1.0801200724426447", "MF1='V S':'trimf',[-1.0801200724426447",
     "[Input1]: input 'q1': term name 'V S' must be an identifier"),
    ("[Input2]", "[Input3]", "expected [Input2], got [Input3]"),
    ("[Input1]", "[Input]", "unexpected section [Input]"),
    ('%afcafl {"points": 81', '%afcafl {"colour": 1, "points": 81',
     "unknown key 'colour' in the %afcafl comment of [Input1]"),
    ("NumRules=125", "NumRules=124", "NumRules=124 but [Rules] has 125 rule lines"),
    ('%afcafl {"points": 81', '%afcafl {"points": 8.5', "points must be an integer, got 8.5"),
    ("Name='q2'", "Name=q2", "Name must be a quoted string, got q2"),
    ("Name='q2'", "Colour='q2'", "unknown key 'Colour' in [Input2]"),
    # the checks of system.py's validate, shared by both formats
    ('{"points": 81', '{"points": 1', "[Input1]: input 'q1': points must be an integer >= 2, "
     "got 1"),
    ("MF2='S':'trimf'", "MF2='VS':'trimf'", "[Input1]: input 'q1': duplicate term name 'VS'"),
    ("Name='in_diagonal'", "Name='in ''diagonal'''", "system name must be a non-empty one-line "
     "string without quotes"),
    ("Range=[-0.8307275205397554 0.16684268707180594]", "Range=[-1e999 0]",
     "[Input1]: input 'q1': lo must be finite, got -inf"),
    # the %afcafl comment's JSON, as json.loads reads it
    ('"format": "afcafl-mamdani/1"', '"format": "other/1"',
     "format 'other/1' is not 'afcafl-mamdani/1'"),
    ('"unit": "rad"', '"unit": 5', "unit must be a string, got 5"),
    ('"unit": "rad"', '"unit": null', "unit must be a string, got None"),
    ('"unit": "rad"', '"unit": [true, {"a": -0}]', "unit must be a string, got [True, {'a': 0}]"),
    ('{"points": 81', '{"points": NaN', "points must be an integer, got nan"),
    ('{"points": 81', '{"points": 8.5, "points": 1', "[Input1]: input 'q1': points must be an "
     "integer >= 2, got 1"),            # a repeated key: its last value counts
    ('{"points": 81,', '{"points": 81 "', "%afcafl comment is not valid JSON: Expecting ',' "
     "delimiter"),
    ('"unit": "rad"', '"unit": "r\\qd"', "%afcafl comment is not valid JSON: Invalid \\escape"),
]


@pytest.mark.slow
@pytest.mark.parametrize("old, new, expected", BAD_FIS, ids=[c[2][:40] for c in BAD_FIS])
def test_bad_fis_files_give_one_line_naming_file_line_and_field(lib, tmp_path, old, new,
                                                                expected):
    assert old in DIAG_FIS
    text = DIAG_FIS.replace(old, new, 1)
    line = DIAG_FIS[:DIAG_FIS.index(old)].count("\n") + 1
    path = tmp_path / "bad.fis"
    path.write_text(text)
    est, message = read_c(lib, path)
    assert est is None
    _check_message(message, path, line, expected, _python_message(path))


def test_file_errors_and_wrong_structures(lib, tmp_path):
    est, message = read_c(lib, tmp_path / "missing.fis")
    assert est is None and message.startswith(f"{tmp_path / 'missing.fis'}: cannot read")
    bad = tmp_path / "bad.fis"
    bad.write_bytes(DIAG_FIS.encode().replace(b"joint angle 1", b"joint \xff angle 1"))
    est, message = read_c(lib, bad)
    line = DIAG_FIS[:DIAG_FIS.index("joint angle 1")].count("\n") + 1
    assert est is None and message.startswith(f"{bad}: line {line}: cannot read: not UTF-8")
    # a valid system that is no IN estimator: read, but not loaded
    text = DIAG_FIS.replace("Name='q3'", "Name='x3'")
    other = tmp_path / "other.fis"
    other.write_text(text)
    est, message = read_c(lib, other)
    assert est is not None and est.structure == 0
    lib.fzs_free(ctypes.byref(est))
    est, message = read_c(lib, other, load=True)
    line = text[:text.index("NumInputs=")].count("\n") + 1
    assert est is None and message == (f"{other}: line {line}: in_diagonal: inputs must be "
                                       f"('q1', 'q2', 'q3'), got ('q1', 'q2', 'x3')")
    with pytest.raises(FuzzyFileError, match=re.escape(message.split(f"line {line}: ")[1])):
        FuzzyInertia(load_system(other))


def test_a_fuzzy_json_is_refused_with_the_conversion_that_works(lib, tmp_path):
    """The C reader takes .fis alone: a file of any other name is refused with one line
    naming the path and the conversion (one that cannot be read says that first, as any);
    that conversion gives a .fis the C reader reads as the Python reader reads the JSON."""
    est, message = read_c(lib, tmp_path / "missing.fuzzy.json")
    assert est is None and message.startswith(f"{tmp_path / 'missing.fuzzy.json'}: cannot read")
    (tmp_path / "in.txt").write_text(DIAG_FIS)
    for path in (SHIPPED_JSON[0], tmp_path / "in.txt"):
        for load in (False, True):
            est, message = read_c(lib, path, load)
            assert est is None and "\n" not in message
            assert message.startswith(f"{path}: not a .fis file: the C reader takes fuzzy "
                                      "systems in the MATLAB .fis form only; convert it with "
                                      "controller.fuzzy.save_system("), message
        err = ctypes.create_string_buffer(1024)
        assert lib.fzs_check_path(str(path).encode(), err, 1024) == -1
        assert err.value.decode() == message
    assert lib.fzs_check_path(b"dir.json/in.FIS", None, 0) == 0
    for path in SHIPPED_JSON:           # the conversion the message names
        converted = tmp_path / path.name.replace(".fuzzy.json", ".fis")
        save_system(load_system(path), converted)
        est, err = read_c(lib, converted, load=True)
        assert est is not None, err
        ints, reals = fuzzy_compiled._tables(load_system(path))
        c_ints, c_reals = tables_of(est)
        assert np.array_equal(c_ints, ints) and np.array_equal(c_reals, reals)
        lib.fzs_free(ctypes.byref(est))


# --- the law ----------------------------------------------------------------------------------

ARM = ArmParameters()
DIAGONAL = FuzzyInertia.from_file(DIAGONAL_FILE)
FULL = FuzzyInertia.from_file(FULL_FILE)
SETTINGS = [(0.0, 0.0, 1.0), (0.002, 0.0, 1.0), (0.0, 0.02, 0.9), (0.002, 0.02, 1.0)]


def configs(mode, td_filter, in_sample, in_scale):
    py = ControllerConfig(mode=mode, gains=PDGains(800.0, 600.0), kt_nm_per_a=ARM.kt_nm_per_a,
                          lengths_m=ARM.lengths_m, phi0_rad=0.379083, td_filter_s=td_filter,
                          in_sample_s=in_sample, in_scale=in_scale, min_det_m2=1e-4,
                          damping=1e-2)
    c = Config(mode=int(mode), Kp=800.0, Kd=600.0, Kt=ARM.kt_nm_per_a, l=(c_double * 3)(*ARM.lengths_m),
               phi0=0.379083, m=(c_double * 3)(*ARM.masses_kg), m_payload=ARM.payload_kg,
               Td_filter=td_filter, IN_scale=in_scale, IN_sample_period=in_sample,
               jacobian_min_det=1e-4, jacobian_damping=1e-2)
    estimator = {Mode.PD: DIAGONAL, Mode.AFCAFL: DIAGONAL, Mode.AFCAFL_FULL: FULL,
                 Mode.AFC_MODEL: ModelInertia(ARM)}[mode]
    return py, c, estimator


class CController:
    def __init__(self, lib, config: Config):
        self.lib = lib
        self.est = Estimator()
        err = ctypes.create_string_buffer(512)
        if config.mode != 4:
            assert lib.fzs_load_builtin(ctypes.byref(self.est), 6 if config.mode == 3 else 3,
                                        err, 512) == 0, err.value
        self.c = Controller()
        assert lib.afc_controller_init(ctypes.byref(self.c), ctypes.byref(config),
                                       ctypes.byref(self.est), err, 512) == 0, err.value
        self.state = State()
        lib.afc_state_init(ctypes.byref(self.state))

    def control(self, t, values):
        out = Output()
        rc = self.lib.afc_control(ctypes.byref(self.c), ctypes.byref(self.state), t,
                                  ctypes.byref(Inputs((c_double * 18)(*values))),
                                  ctypes.byref(out))
        assert rc == 0
        return out

    def advance(self, out, t, h):
        self.lib.afc_advance(ctypes.byref(self.c), ctypes.byref(self.state), ctypes.byref(out),
                             t, h)

    def close(self):
        self.lib.afc_controller_free(ctypes.byref(self.c))
        self.lib.fzs_free(ctypes.byref(self.est))


def flat_c(out: Output):
    return (list(out.current) + list(out.inertia) + list(out.td_estimate) + list(out.td_raw)
            + list(out.qdd_ref) + list(out.xdd_ref) + list(out.task_error) + [out.det_ja])


def flat_py(out):
    r = out.rmac
    return (list(out.current) + list(out.inertia) + list(out.td_estimate) + list(out.td_raw)
            + list(r.qdd_ref) + list(r.xdd_ref) + list(r.task_error) + [r.det_ja])


def state_c(s: State):
    return ((tuple(s.td_filtered) if s.has_td_filtered else None), s.last_step,
            (tuple(s.in_held) if s.has_in_held else None), s.next_sample)


def state_py(s: ControllerState):
    return (s.td_filtered, s.last_step_s, s.in_held, s.next_sample_s)


def path_inputs(n=600, seed=1):
    """Measurements near the circle (q from the inverse kinematics, perturbed) with the
    reference at t, 0 to pi s."""
    rng = np.random.default_rng(seed)
    circle = Circle()
    h = math.pi / n
    for k in range(n + 1):
        t = k * h
        ref = circle.at(t)
        q = inverse_kinematics((ref.x, ref.y), 0.379083) + rng.normal(scale=1e-3, size=3)
        qd = np.linalg.solve(augmented_jacobian(q), [ref.xd, ref.yd, 0.0]) + \
            rng.normal(scale=1e-2, size=3)
        qdd = rng.normal(scale=1.0, size=3)
        tau = rng.normal(scale=0.05, size=3)
        yield t, h, [*q, *qd, *qdd, *tau, *ref]


def random_states(n=200, seed=2):
    """Random measurements, references and controller states (some near the singular
    Jacobian q2 = 0, some outside the fuzzy systems' ranges)."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        q = rng.uniform([-3.0, -2.5, -3.0], [3.0, 2.5, 3.0])
        if k % 10 == 0:
            q[1] = rng.normal(scale=1e-4)        # damped solve
        values = [*q, *rng.normal(size=3) * 2, *rng.normal(size=3) * 10,
                  *rng.normal(size=3) * 0.2, *rng.uniform(-0.7, 0.7, size=2),
                  *rng.normal(size=4) * 0.4]
        t = float(rng.uniform(0, 4))
        state = ControllerState(
            td_filtered=tuple(rng.normal(size=3) * 0.1) if k % 3 else None,
            last_step_s=float(rng.uniform(1e-5, 1e-2)),
            in_held=tuple(rng.uniform(0.001, 0.1, size=6)) if k % 4 else None,
            next_sample_s=t + float(rng.choice([-1e-3, 0.0, 1e-12, 1e-3])))
        yield t, values, state


def to_c_state(s: ControllerState) -> State:
    c = State()
    if s.td_filtered is not None:
        c.has_td_filtered, c.td_filtered = 1, (c_double * 3)(*s.td_filtered)
    c.last_step = s.last_step_s
    if s.in_held is not None:
        c.has_in_held, c.in_held = 1, (c_double * 6)(*s.in_held)
    c.next_sample = s.next_sample_s
    return c


def py_measurement(values):
    return Measurement(tuple(values[0:3]), tuple(values[3:6]), tuple(values[6:9]),
                       tuple(values[9:12])), Sample(*values[12:])


MEASURED: dict = {}


@pytest.mark.parametrize("settings", SETTINGS,
                         ids=[f"filter{f}-sample{s}-scale{k}" for f, s, k in SETTINGS])
@pytest.mark.slow
@pytest.mark.parametrize("mode", list(Mode), ids=[m.label for m in Mode])
def test_law_matches_python_along_the_path_and_at_random_states(lib, mode, settings):
    py_config, c_config, estimator = configs(mode, *settings)
    ctl = CController(lib, c_config)
    worst, bitwise, damped = 0.0, True, 0
    try:
        # the circle, the state carried on by each side's advance
        state = ControllerState()
        for t, h, values in path_inputs():
            meas, ref = py_measurement(values)
            out = control(py_config, estimator, state, t, meas, ref)
            c_out = ctl.control(t, values)
            worst = max(worst, relative_error(flat_c(c_out), flat_py(out)))
            bitwise &= flat_c(c_out) == flat_py(out) and bool(c_out.damped) == out.rmac.damped
            state = advance(py_config, state, out, t, h)
            ctl.advance(c_out, t, h)
            assert state_c(ctl.state) == state_py(state)
        # random states, one control and one advance each
        for t, values, state in random_states():
            meas, ref = py_measurement(values)
            out = control(py_config, estimator, state, t, meas, ref)
            ctl.state = to_c_state(state)
            c_out = ctl.control(t, values)
            assert bool(c_out.damped) == out.rmac.damped
            damped += out.rmac.damped
            worst = max(worst, relative_error(flat_c(c_out), flat_py(out)))
            bitwise &= flat_c(c_out) == flat_py(out)
            ctl.advance(c_out, t, 1e-3)
            assert state_c(ctl.state) == state_py(advance(py_config, state, out, t, 1e-3))
    finally:
        ctl.close()
    print(f"{mode.label} {settings}: max relative error {worst:.3g}, bit for bit {bitwise}, "
          f"damped solves {damped}")
    assert damped > 0
    assert worst <= REL


def test_config_errors_name_the_parameter(lib):
    _, base, _ = configs(Mode.AFC_MODEL, 0.0, 0.0, 1.0)
    err = ctypes.create_string_buffer(256)
    for field, value, message in (("Kt", 0.0, "Kt = 0.0 must be > 0"),
                                  ("Td_filter", -1.0, "Td_filter = -1.0 must be >= 0"),
                                  ("phi0", math.nan, "phi0 = nan is not finite"),
                                  ("Kp", -800.0, "Kp = -800.0 must be positive and finite"),
                                  ("m_payload", -0.5, "m_payload = -0.5 must be >= 0"),
                                  ("mode", 7, "mode = 7 is not a controller mode")):
        config = Config.from_buffer_copy(base)
        setattr(config, field, value)
        assert lib.afc_config_check(ctypes.byref(config), err, 256) == -1
        assert err.value.decode().startswith(message), err.value
    # the Python messages for the same values
    with pytest.raises(ValueError, match="Kt = 0.0 must be > 0"):
        ControllerConfig(kt_nm_per_a=0.0)
    with pytest.raises(ValueError, match="Td_filter = -1.0 must be >= 0"):
        ControllerConfig(td_filter_s=-1.0)
    with pytest.raises(ValueError, match="phi0 = nan is not finite"):
        ControllerConfig(phi0_rad=math.nan)
    # a full system for a diagonal mode is refused
    est = Estimator()
    assert lib.fzs_load_builtin(ctypes.byref(est), 6, err, 256) == 0
    config = Config.from_buffer_copy(base)
    config.mode = 2
    c = Controller()
    assert lib.afc_controller_init(ctypes.byref(c), ctypes.byref(config), ctypes.byref(est),
                                   err, 256) == -1
    assert "is a full IN system; mode afcafl needs a diagonal one" in err.value.decode()
    lib.fzs_free(ctypes.byref(est))


def test_nonfinite_inputs_give_nan_outputs(lib):
    _, config, _ = configs(Mode.AFCAFL, 0.0, 0.0, 1.0)
    ctl = CController(lib, config)
    values = next(path_inputs())[2]
    values[7] = math.nan
    out = Output()
    assert lib.afc_control(ctypes.byref(ctl.c), ctypes.byref(ctl.state), 0.0,
                           ctypes.byref(Inputs((c_double * 18)(*values))), ctypes.byref(out)) == -3
    assert all(math.isnan(v) for v in flat_c(out))
    ctl.close()
