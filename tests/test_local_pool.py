"""The campaign's pool of forked workers (harness/studies/executor.py LocalPool): a worker
that dies says how."""
import ctypes
import faulthandler
import os
import shutil
import sys

import _ctypes
import pytest

from harness.studies import campaign
from harness.studies.executor import completed, local_pool


def _crash():
    faulthandler._sigsegv()  # a segmentation fault, as a broken C library would make


def _exit_3():
    os._exit(3)


def _double(x):
    return 2 * x


def _refuse():
    raise RuntimeError("this worker cannot start")


def _errors(pool, fn):
    return [error for _, _, error in completed([pool.submit(fn), pool.submit(_double, 1)])]


def test_a_crashed_worker_names_its_signal_and_leaves_its_stack(tmp_path):
    stacks = tmp_path / "worker-stacks"
    with local_pool(2, stacks=stacks) as pool:
        errors = _errors(pool, _crash)
    dead = [e for e in errors if e]
    assert dead and all(e.startswith("WorkerDied: worker process ") for e in dead), errors
    assert "was killed by SIGSEGV, its stack in " in dead[0]
    stack = dead[0].split("its stack in ")[1].split(" (")[0]
    text = open(stack).read()
    assert "Segmentation fault" in text and "_crash" in text, text
    assert [p.name for p in stacks.iterdir()] == [os.path.basename(stack)]  # only the crash's


def test_a_worker_that_exits_names_its_code(tmp_path):
    with local_pool(1, stacks=tmp_path / "s") as pool:
        errors = _errors(pool, _exit_3)
    assert errors[0] and "exited with code 3" in errors[0] and "stack" not in errors[0]
    assert not (tmp_path / "s").exists()  # no worker crashed: no stack folder left


def test_a_healthy_pool_leaves_no_stack_folder(tmp_path):
    with local_pool(2, stacks=tmp_path / "s") as pool:
        assert sorted(r for _, r, _ in completed([pool.submit(_double, i) for i in range(4)])) \
            == [0, 2, 4, 6]
    assert not (tmp_path / "s").exists()


def test_a_task_that_raises_is_not_a_dead_worker():
    with local_pool(1) as pool:
        (error,) = [e for _, _, e in completed([pool.submit(_double, None)])]
    assert error.startswith("TypeError")  # a task's own error, as it is


def test_an_initializer_that_raises_leaves_its_traceback(tmp_path):
    with local_pool(1, _refuse, stacks=tmp_path / "s") as pool:
        (error,) = [e for _, _, e in completed([pool.submit(_double, 1)])]
    assert "exited with code 0, its stack in " in error, error
    text = open(error.split("its stack in ")[1].split(" (")[0]).read()
    assert "RuntimeError: this worker cannot start" in text and "_refuse" in text, text


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers: Linux")
def test_campaign_workers_start_beside_a_library_whose_path_is_not_utf8(tmp_path):
    """A library loaded from a folder whose name is not UTF-8 (test_hostile_host unpacks an
    FMU so, in the same process under xdist): threadpoolctl, which gives the campaign's
    workers one BLAS thread, cannot read its path; the workers start all the same."""
    folder = os.fsencode(tmp_path) + b"/lib\xff"
    os.mkdir(folder)
    shutil.copy(_ctypes.__file__, os.fsdecode(folder + b"/copy.so"))
    ctypes.CDLL(folder + b"/copy.so")  # never unloaded: as the hostile host's FMU
    with local_pool(2, campaign._forked_worker, stacks=tmp_path / "s") as pool:
        assert [(r, e) for _, r, e in completed([pool.submit(_double, 2)])] == [(4, None)]
    assert not (tmp_path / "s").exists()
