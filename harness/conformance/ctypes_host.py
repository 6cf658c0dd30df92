"""A bare FMI host in pure Python (ctypes, no packages): runs under any interpreter, so the
checks can load an FMU into a Python of another version or with nothing installed.

    python ctypes_host.py DIR MODEL GUID [URI]

instantiates the extracted FMU in DIR (URI defaults to DIR/resources as a file URI), frees
it, and prints one JSON line: whether instantiation worked, the messages logged and the
libpython files mapped into the process.
"""
import ctypes
import json
import sys
from pathlib import Path

LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_char_p)
ALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p)


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", ctypes.c_void_p), ("componentEnvironment", ctypes.c_void_p)]


def main(argv):
    folder, model, guid = Path(argv[0]), argv[1], argv[2]
    uri = argv[3] if len(argv) > 3 else (folder / "resources").as_uri()
    messages = []

    def log(env, name, status, category, message):
        messages.append([status, message.decode("utf-8", "replace")])

    libc = ctypes.CDLL(None)
    libc.calloc.restype = ctypes.c_void_p
    libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    callbacks = Callbacks(LOGGER(log), ALLOC(libc.calloc), FREE(libc.free), None, None)
    lib = ctypes.CDLL(str(folder / "binaries" / "linux64" / f"{model}.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                    ctypes.c_char_p, ctypes.POINTER(Callbacks), ctypes.c_int,
                                    ctypes.c_int]
    c = lib.fmi2Instantiate(b"ctypes", 1, guid.encode(), uri.encode(), ctypes.byref(callbacks),
                            0, 0)
    result = {"instantiated": bool(c), "messages": messages}
    if c:
        lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
        lib.fmi2FreeInstance(c)
    maps = Path("/proc/self/maps").read_text().splitlines()
    result["libpython"] = sorted({line.split()[-1] for line in maps if "libpython" in line})
    result["python"] = f"{sys.version_info.major}.{sys.version_info.minor}"
    print(json.dumps(result))


if __name__ == "__main__":
    main(sys.argv[1:])
