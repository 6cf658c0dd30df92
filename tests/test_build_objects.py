"""fmus/platforms.py compiles each .c file once per command and links the objects into every
library that has it: an object is reused only where its source and every header it read are
the same bytes and the command differs in nothing they see (a macro none of them names, an
include folder that gives none of them), and a library is what a compile of all its files at
once would give."""
import ctypes
import dataclasses
import shutil
from pathlib import Path

import pytest

from fmus import platforms, windows_runtime

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler cc")

SHARED = ('#include "scale.h"\n'
          '__attribute__((visibility("default"))) double scaled(double x) { return SCALE * x; }\n')
OWN = '__attribute__((visibility("default"))) int model(void) { return %d; }\n'


def _library(folder: Path, scale: str, model: int, platform=platforms.LINUX64,
             before=(), after=(), shared=SHARED) -> Path:
    """A library of two files under ``folder``: shared.c (with its header scale.h, in inc/)
    and own.c, the include folders ``before``, inc/ and ``after``; returns the built
    library."""
    src = folder / "sources"
    (src / "inc").mkdir(parents=True)
    (src / "shared.c").write_text(shared)
    (src / "inc" / "scale.h").write_text(f"#define SCALE {scale}\n")
    (src / "own.c").write_text(OWN % model)
    out = folder / "lib.so"
    platforms.compile_library(platform, "M", src, ["shared.c", "own.c"],
                              [*before, src / "inc", *after], out)
    return out


def _scaled(path: Path) -> float:
    lib = ctypes.CDLL(str(path))
    lib.scaled.restype, lib.scaled.argtypes = ctypes.c_double, [ctypes.c_double]
    return lib.scaled(1.5)


def _objects(c_file: str) -> int:
    return sum(len(objs) for key, objs in platforms._OBJECTS.items() if key[1] == c_file)


def test_an_object_is_reused_only_where_its_source_and_headers_are_the_same(tmp_path):
    shared, own = _objects("shared.c"), _objects("own.c")
    libraries = [_library(tmp_path / "a", "2.0", 1),
                 _library(tmp_path / "b", "2.0", 2),   # shared.c the same: reused
                 _library(tmp_path / "c", "3.0", 3)]   # its header changed: compiled
    assert [_scaled(lib) for lib in libraries] == [3.0, 3.0, 4.5]
    assert [ctypes.CDLL(str(lib)).model() for lib in libraries] == [1, 2, 3]
    assert _objects("shared.c") - shared == 2 and _objects("own.c") - own == 3


def test_a_macro_no_file_it_read_names_does_not_compile_an_object_again(tmp_path):
    """As the FMI 3.0 build adds the layer's prefix macro to the FMI 2.0 FMUs' commands (a
    SCALE of this test's own: no object of another test serves)."""
    shared = _objects("shared.c")
    with_macro = dataclasses.replace(platforms.LINUX64, flags=platforms.LINUX64.flags +
                                     ("-DUNSEEN_PREFIX=p_",))
    assert _scaled(_library(tmp_path / "a", "1.25", 1)) == 1.875
    assert _scaled(_library(tmp_path / "b", "1.25", 2, with_macro)) == 1.875
    assert _objects("shared.c") - shared == 1                           # reused
    # a file that names the macro is compiled with it: its object differs
    named = ("#ifdef UNSEEN_PREFIX\n#define TWICE 2.0\n#else\n#define TWICE 1.0\n#endif\n" +
             SHARED.replace("SCALE * x", "SCALE * x * TWICE"))
    assert _scaled(_library(tmp_path / "c", "1.25", 3, shared=named)) == 1.875
    assert _scaled(_library(tmp_path / "d", "1.25", 4, with_macro, shared=named)) == 3.75
    assert _objects("shared.c") - shared == 3


def test_an_include_folder_is_told_apart_only_where_a_file_read_could_come_from_it(tmp_path):
    """An include folder added that holds no file of a name the object read reuses it (the
    FMI 3.0 headers, which the controller's files never include); one that holds such a
    file compiles again (a SCALE of this test's own: no object of another test serves)."""
    shared = _objects("shared.c")
    unrelated, shadowing = tmp_path / "unrelated", tmp_path / "shadowing"
    unrelated.mkdir()
    (unrelated / "fmi3Functions.h").write_text("#error never read\n")
    shadowing.mkdir()
    (shadowing / "scale.h").write_text("#define SCALE 5.0\n")
    assert _scaled(_library(tmp_path / "a", "1.75", 1)) == 2.625
    assert _scaled(_library(tmp_path / "b", "1.75", 2, after=[unrelated])) == 2.625
    assert _objects("shared.c") - shared == 1                           # reused
    # searched before the library's own inc/, its scale.h is the one read: not reused
    assert _scaled(_library(tmp_path / "c", "1.75", 3, before=[shadowing])) == 7.5
    assert _objects("shared.c") - shared == 2


def test_a_failed_compile_names_the_platform_and_the_file(tmp_path):
    src = tmp_path / "sources"
    src.mkdir()
    (src / "broken.c").write_text("int f(void) { return undeclared(); }\n")
    with pytest.raises(platforms.PlatformError, match=r"linux64: compiling broken.c failed"):
        platforms.compile_library(platforms.LINUX64, "M", src, ["broken.c"], [], tmp_path / "x.so")


def test_depfile_prerequisites():
    text = "/o/x.o: /s/a.c /s/my\\ dir/b.h \\\n  /usr/include/stdio.h\n"
    assert platforms._depfile_inputs(text) == ["/s/a.c", "/s/my dir/b.h",
                                               "/usr/include/stdio.h"]


def test_a_ziglang_package_without_the_mingw_files_is_one_clear_line(tmp_path, monkeypatch):
    """The Windows link takes mingw-w64's .def files and sources from the ziglang package,
    where they lie by a version detail: one missing fails the build with one line naming it."""
    monkeypatch.setattr(windows_runtime, "mingw", lambda: tmp_path / "no-mingw")
    monkeypatch.setattr(windows_runtime, "_MADE", {})  # none made yet in this process
    src = tmp_path / "sources"
    src.mkdir()
    (src / "a.c").write_text("int a(void) { return 1; }\n")
    with pytest.raises(platforms.PlatformError) as e:
        platforms.compile_library(platforms.WIN64, "M", src, ["a.c"], [], tmp_path / "M.dll")
    assert str(e.value).startswith(f"win64: the ziglang package has no {tmp_path}/no-mingw/")
    assert "\n" not in str(e.value)
