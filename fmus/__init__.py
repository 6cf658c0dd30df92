"""FMU glue shared by both FMUs (framework.py; native/: the FMI layer fmi2_layer.c and its
bridge to the Python models pyfmi2.c), one thin module per FMU, and the build (build.py).
The physics and control laws live in plant/ and controller/."""
