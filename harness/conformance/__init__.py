"""FMI conformance of the built FMUs on the engine: `afcafl check` (check.py), the
cross-check material (crosscheck.py), other hosts (hosts.py; fmpy_host.py and ctypes_host.py
run by path in other interpreters; native/fmu_host.c, a native C host)."""
