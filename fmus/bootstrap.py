"""Loads an FMU's slave object from its resources folder; copied into every FMU.

The native layer (native/pyfmi2.c) imports this file by path and calls ``instantiate``. The
FMU's Python packages are imported *isolated*: modules of the same names that the host
already has (for example this project's own ``plant`` in a Python host) are set aside while
the FMU imports its own copies, then restored. The FMU's copies stay reachable through the
objects that use them and, for inspection, under private names in ``sys.modules``.
"""
import importlib
import json
import sys
from pathlib import Path

DESCRIPTOR = "afcafl_fmu.json"
ERROR = 3
_CACHE = "_afcafl_fmu_loaded"  # a module in sys.modules that remembers loaded classes


def _log(log_queue, msg):
    log_queue.append((ERROR, "logStatusError", msg))


def _own_top_level_names(resources: Path):
    names = {p.name for p in resources.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    names |= {p.stem for p in resources.glob("*.py") if p.name != Path(__file__).name}
    return names


def _isolated_import(resources: Path, module: str, cls: str, prefix: str):
    own = _own_top_level_names(resources)

    def ours(name):
        return name.split(".", 1)[0] in own

    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if ours(k)}
    sys.path.insert(0, str(resources))
    try:
        return getattr(importlib.import_module(module), cls)
    finally:
        sys.path.remove(str(resources))
        loaded = {k: sys.modules.pop(k) for k in list(sys.modules) if ours(k)}
        for k, m in loaded.items():
            sys.modules[f"{prefix}.{k}"] = m
        sys.modules.update(saved)


def instantiate(instance_name, resources, resource_uri, guid, visible, logging_on, log_queue):
    """Return the slave object, or None after logging why it cannot be made."""
    res = Path(resources)
    try:
        desc = json.loads((res / DESCRIPTOR).read_text())
    except (OSError, ValueError) as e:
        _log(log_queue, f"cannot read {res / DESCRIPTOR}: {e}")
        return None
    if guid and guid != desc["guid"]:
        _log(log_queue, f"fmi2Instantiate: GUID {guid} does not match this FMU's {desc['guid']}")
        return None
    cache = sys.modules.setdefault(_CACHE, type(sys)(_CACHE)).__dict__
    key = (str(res), desc["guid"])
    try:
        if key not in cache:
            prefix = f"_afcafl_fmu_{desc['model']}_{abs(hash(key)):x}"
            cache[key] = _isolated_import(res, desc["module"], desc["class"], prefix)
        # debug logging (logging_on) is filtered by the native layer, not by the model
        return cache[key](instance_name=instance_name, resources=resources, visible=visible,
                          log_queue=log_queue)
    except ModuleNotFoundError as e:
        _log(log_queue, f"fmi2Instantiate: the Python module '{e.name}' is missing from the "
                        f"Python environment {sys.executable} (sys.prefix {sys.prefix}); "
                        f"this FMU was built for {desc.get('python', '?')}")
        return None
