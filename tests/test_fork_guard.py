"""The test harness's guard: a process forked inside a test that returns into pytest exits there."""
import os


def test_a_forked_process_that_returns_into_pytest_exits_without_reporting():
    pid = os.fork()
    if pid == 0:
        return                 # the child goes back into pytest: conftest's guard must end it (status 70)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 70
