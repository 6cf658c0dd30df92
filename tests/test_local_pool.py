"""The campaign's pool of forked workers (harness/studies/executor.py LocalPool): a worker
that dies says how."""
import faulthandler
import os

from harness.studies.executor import completed, local_pool


def _crash():
    faulthandler._sigsegv()  # a segmentation fault, as a broken C library would make


def _exit_3():
    os._exit(3)


def _double(x):
    return 2 * x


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
