"""libcosim (libcosimpy, built on FMI Library) as a second master: the one driver every part of
the project uses (the pair benchmark, ``afcafl check``, the SSP tests).

libcosim runs in a process of its own, so that its native state, logging and crashes stay out
of the caller's, and the FMUs are loaded by FMI Library as other tools load them. A job is
either the plant-controller pair (the two FMUs connected as the master connects them) or an
SSP archive as shipped; the driver steps it, records what it is asked to record and answers
with one JSON line.
"""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap
from typing import Dict, Mapping, Optional, Sequence, Tuple

#: the pair's connections: (plant output, controller input) for q, qd, qdd, tau; I back
PAIR_SENSORS = ("q", "qd", "qdd", "tau")

DRIVER = textwrap.dedent("""
    import json, sys, time
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.WARNING)
    job = json.loads(sys.argv[1])
    if job["kind"] == "pair":
        ex = CosimExecution.from_step_size(step_size=job["step_ns"])
        for name in ("plant", "controller"):
            ex.add_local_slave(CosimLocalSlave(fmu_path=job[name], instance_name=name))
    else:
        ex = CosimExecution.from_ssp_file(job["ssp"], step_size=job["step_ns"])
    idx = {s.name.decode(): s.index for s in ex.slave_infos()}
    ref = {s: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
           for s, i in idx.items()}
    if job["kind"] == "pair":
        p, c = idx["plant"], idx["controller"]
        for s in job["sensors"]:
            for i in (1, 2, 3):
                ex.connect_real_variables(p, ref["plant"][f"{s}[{i}]"], c,
                                          ref["controller"][f"{s}[{i}]"])
        for i in (1, 2, 3):
            ex.connect_real_variables(c, ref["controller"][f"I[{i}]"], p, ref["plant"][f"I[{i}]"])
        for name, value in job["start"].items():
            setter = ex.integer_initial_value if isinstance(value, int) else ex.real_initial_value
            setter(c, ref["controller"][name], value)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)

    def values(names, integer=False):
        get = obs.last_integer_values if integer else obs.last_real_values
        return [get(idx[s], [ref[s][v]])[0] for s, v in names]

    ok = ex.step(job["warmup"]) if job["warmup"] else True  # initialization, not timed
    rows, done = [], 0
    w0, c0 = time.perf_counter(), time.process_time()
    while ok and done < job["steps"]:
        n = min(job["every"] or job["steps"], job["steps"] - done)
        ok = ex.step(n)
        done += n
        if ok and job["every"] and done % job["every"] == 0:
            rows.append([job["warmup"] + done] + values(job["record"]))
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    final = values(job["record"]) if ok else []
    integers = values(job["integers"], integer=True) if ok else []
    print("RESULT", json.dumps({"ok": bool(ok), "wall_s": wall, "cpu_s": cpu, "steps": done,
                                "rows": rows, "final": final, "integers": integers}))
""")


class LibcosimError(RuntimeError):
    """libcosim did not answer (not installed, crashed, or its output had no result)."""


def available() -> bool:
    return importlib.util.find_spec("libcosimpy") is not None


def _run(job: dict, timeout: float, wrapper: Sequence[str] = ()) -> dict:
    if not available():
        raise LibcosimError("libcosimpy is not installed (the test extra: pip install "
                            "'.[test]')")
    p = subprocess.run([*wrapper, sys.executable, "-c", DRIVER, json.dumps(job)],
                       capture_output=True, text=True, timeout=timeout)
    lines = [line for line in p.stdout.splitlines() if line.startswith("RESULT ")]
    if p.returncode != 0 or not lines:
        raise LibcosimError(f"libcosim exited {p.returncode}: "
                            f"{(p.stdout + p.stderr).strip()[-400:]}")
    result = json.loads(lines[-1][len("RESULT "):])
    # what libcosim logged (its warnings: e.g. a parameter set naming a missing variable)
    result["log"] = "\n".join(line for line in (p.stdout + p.stderr).splitlines()
                              if not line.startswith("RESULT "))
    return result


def _job(step_s: float, steps: int, record: Sequence[str], every: int, warmup: int,
         integers: Sequence[str]) -> dict:
    return {"step_ns": round(step_s * 1e9), "steps": steps, "every": every, "warmup": warmup,
            "record": [name.split(".", 1) for name in record],
            "integers": [name.split(".", 1) for name in integers]}


def pair(plant_fmu: str, controller_fmu: str, step_s: float, steps: int,
         start: Optional[Mapping[str, object]] = None,
         record: Sequence[str] = ("plant.x", "plant.y"), every: int = 0, warmup: int = 0,
         integers: Sequence[str] = (), timeout: float = 300,
         wrapper: Sequence[str] = ()) -> Dict:
    """The plant and the controller coupled by libcosim's fixed-step algorithm: ``warmup``
    steps (initialization included, not timed), then ``steps`` timed ones. ``start``: the
    controller's start values (an int sets an Integer). Answers ok, wall_s, cpu_s, steps,
    rows (every ``every`` steps: [step, *record]), final (record's last values), integers
    (the last values of ``integers``) and log (what libcosim printed). ``wrapper``: a
    command the driver's process runs under (the benchmark's valgrind)."""
    job = _job(step_s, steps, record, every, warmup, integers)
    job.update(kind="pair", plant=str(plant_fmu), controller=str(controller_fmu),
               sensors=list(PAIR_SENSORS), start=dict(start or {}))
    return _run(job, timeout, wrapper)


def ssp(archive: str, step_s: float, steps: int, record: Sequence[str], every: int = 0,
        integers: Sequence[str] = (), timeout: float = 600) -> Dict:
    """An SSP archive as shipped (its connections and default parameter set), stepped the
    same way (initialization in the first step)."""
    job = _job(step_s, steps, record, every, 0, integers)
    job.update(kind="ssp", ssp=str(archive))
    return _run(job, timeout)


__all__: Tuple[str, ...] = ("LibcosimError", "available", "pair", "ssp")
