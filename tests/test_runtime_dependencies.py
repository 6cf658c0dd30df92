"""What the FMUs need at run time: numpy and the standard library, scipy for the adaptive
solvers only (issue 11, item 5). Each test runs a fresh interpreter in which scipy cannot
be imported (``sys.modules['scipy'] = None``, as if it were not installed)."""
import json
import subprocess
import sys

import pytest

from plant import SOLVERS

NO_SCIPY = """
import json, sys
sys.modules["scipy"] = None  # `import scipy...` raises ImportError from here on
from harness.engine.fmu import FmuError, Instance, load
plant_fmu, controller_fmu = sys.argv[1:3]
load(plant_fmu), load(controller_fmu)  # the host's part: fmpy reads the model descriptions
before = set(sys.modules)
report = {}
with Instance(plant_fmu, "arm") as arm:  # RK4, the default
    arm.initialize()
    for k in range(10):
        arm.set({"I[1]": 0.1 * k})
        arm.do_step(k * 1e-3, 1e-3)
    report["rk4_q"] = arm.get_real(["q[1]", "q[2]", "q[3]"]).tolist()
for mode in (1, 2, 3, 4):  # every control law, with the built-in estimators
    with Instance(controller_fmu, "ctrl") as c:
        c.initialize({"mode": mode})
        c.do_step(0.0, 1e-3)
        report[f"mode{mode}_I"] = c.get_real(["I[1]", "I[2]", "I[3]"]).tolist()
new = sorted(set(sys.modules) - before)
for solver in (2, 3):
    with Instance(plant_fmu, "arm") as arm:
        try:
            arm.initialize({"solver": solver})
            report[f"solver{solver}"] = None
        except FmuError as e:
            report[f"solver{solver}"] = [e.function, e.status, [m.text for m in e.messages]]
report["new_modules"] = new
report["stdlib"] = sorted(sys.stdlib_module_names)
report["executable"] = sys.executable
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def without_scipy(plant_fmu, controller_fmu):
    out = subprocess.run([sys.executable, "-c", NO_SCIPY, str(plant_fmu), str(controller_fmu)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.slow
def test_rk4_and_the_built_in_estimators_run_without_scipy(without_scipy):
    r = without_scipy
    assert all(abs(x) < 10 for x in r["rk4_q"])
    for mode in (1, 2, 3, 4):
        assert all(abs(x) < 1e3 for x in r[f"mode{mode}_I"])


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["dop853", "lsoda"])
def test_an_adaptive_solver_without_scipy_is_an_fmi2Error_at_initialization(without_scipy,
                                                                           solver):
    function, status, messages = without_scipy[f"solver{SOLVERS.index(solver) + 1}"]
    assert (function, status) == ("fmi2EnterInitializationMode", 3)
    errors = [m for m in messages if "scipy" in m]
    assert len(errors) == 1 and "\n" not in errors[0].strip() and "Traceback" not in errors[0]
    assert errors[0].startswith(f"enter_initialization: solver {solver} needs scipy, which "
                                f"the Python interpreter {without_scipy['executable']} cannot "
                                f"import"), errors[0]


@pytest.mark.slow
def test_the_fmus_import_nothing_beyond_numpy_and_the_standard_library(without_scipy):
    """Every module the two FMUs loaded (in the host that had fmpy and numpy already) is
    the FMUs' own isolated code, numpy's or the standard library's."""
    stdlib = set(without_scipy["stdlib"])
    others = [m for m in without_scipy["new_modules"]
              if not m.startswith("_afcafl_fmu") and m.split(".")[0] not in stdlib
              and m.split(".")[0] != "numpy"]
    assert others == [], others
    # and the FMUs' own code is the project's and pythonfmu's (which the FMU carries)
    own = {m.split(".")[1] for m in without_scipy["new_modules"]
           if m.startswith("_afcafl_fmu_") and "." in m}
    assert own <= {"plant", "controller", "fmus", "pythonfmu", "plant_fmu", "controller_fmu"}, own
