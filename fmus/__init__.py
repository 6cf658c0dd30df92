"""FMU glue: the shared FMI layer (framework.py, native/pyfmi2.c), one thin module per FMU,
and the build (build.py). The physics and control laws live in plant/ and controller/."""
