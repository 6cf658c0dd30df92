"""Bad input stays a clear error on every platform (issue 23): the project's C host
(harness/conformance/native/fmu_host.c) gives the standalone FMUs the same bad input as a
linux64 program and as a win64 one under wine (tests/test_platforms.py builds both), and
each platform answers with the same FMI statuses and the same one-line messages (paths
aside, which name the platform's view of the same folder).

Each case: a bad parameter, a value out of its declared range, NaN, calls in the wrong
order, a bad estimator path, a bad disturbance time.
"""
from __future__ import annotations

import pytest
from test_platforms import _md, _vr, extracted, hosts_built  # noqa: F401 (fixtures)

from harness.conformance import platforms as hosts

pytestmark = pytest.mark.slow

#: name -> (model, scenario, settings by variable name, what the error says, the call)
CASES = {
    "bad parameter": ("ThreeLinkArm", "run", {"R:l[1]": "0"}, "l[1] = 0.0", "enter"),
    "below its minimum": ("ThreeLinkArm", "run", {"R:l[1]": "-0.25"},
                          "l[1] = -0.25 is below its minimum 0.0", "set_real"),
    "out of range": ("Disturbance", "run", {"I:kind": "6"},
                     "kind = 6 is above its maximum 5", "set_integer"),
    "NaN": ("ThreeLinkArm", "run", {"R:q0[1]": "nan"}, "q0[1]", "set_real"),
    "NaN in the loop": ("AfcaflArm", "run", {"R:radius": "nan"}, "radius", "set_real"),
    "wrong call sequence": ("ThreeLinkArm", "errors", {}, "fmi2DoStep", "doStep_before_init"),
    "bad estimator path": ("AfcaflController", "run", {"S:fuzzy_diagonal": "no/such/file.fis"},
                           "no/such/file.fis", "enter"),
    "bad pulse period": ("Disturbance", "run", {"I:kind": "3", "R:pulse_period": "0"},
                         "pulse_period = 0.0 must be positive", "enter"),
}


def _settings(md, named):
    out = []
    for key, value in named.items():
        kind, _, name = key.partition(":")
        out.append(f"{kind}{_vr(md, name)}={value}")
    return out


def _answers(p, folder, posix: bool):
    """The host's result lines and the FMU's log lines, the folder's path taken out."""
    shown = str(folder) if posix else hosts.windows_path(folder)
    return [line.replace(shown, "<FMU>") for line in p.stdout.splitlines()]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_the_same_clear_error_on_linux64_and_win64(hosts_built, extracted,
                                                               case):
    model, scenario, named, says, call = CASES[case]
    md = _md(model)
    folder = extracted[model]
    runs = []
    for host, posix in zip(hosts_built, (True, False)):
        p = hosts.run(host, folder, model, md.guid, scenario, _settings(md, named))
        assert p.returncode == 0 and "end" in p.stdout.splitlines(), (host.name, p.stdout,
                                                                      p.stderr[-500:])
        runs.append(_answers(p, folder, posix))
    linux, win = runs
    assert win == linux
    errors = [line for line in linux if line.startswith("log native 3 ")]
    assert errors and all("|" not in line for line in errors), linux  # each one line
    assert any(says in line for line in errors), errors
    assert any(line.split()[:2] == [call, "3"] or line.startswith(f"{call} ") and
               line.split()[-1] == "3" for line in linux), linux  # fmi2Error from that call
