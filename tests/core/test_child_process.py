"""Children that end with their parent, however it ends: a parent killed with SIGKILL (no atexit,
no finally) still takes its child with it, also when the child was started from a worker
thread that ended long before."""

import os
import signal
import subprocess
import sys
import time

import pytest

PARENT = """
import subprocess, sys, threading, time
from vioquad_drake.core.child_process import die_with_parent, from_a_lasting_thread
start = lambda: subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                                 preexec_fn=die_with_parent)
if sys.argv[1] == "thread":
    box = {}
    t = threading.Thread(target=lambda: box.update(p=from_a_lasting_thread(start)))
    t.start(); t.join()
    child = box["p"]
else:
    child = start()
print(child.pid, flush=True)
time.sleep(60)
"""


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"      # a zombie has ended
    except FileNotFoundError:
        return False


def kill_parent_then_child_is_gone(script, args, settle_s=0.5, timeout_s=5.0) -> bool:
    """Run `python -c script *args` (it prints its child's pid), check the child lives,
    SIGKILL the parent: whether the child is gone within `timeout_s`."""
    parent = subprocess.Popen([sys.executable, "-c", script, *args], stdout=subprocess.PIPE,
                              text=True, env={**os.environ, "PYTHONPATH": os.getcwd()})
    child = int(parent.stdout.readline())
    time.sleep(settle_s)
    assert alive(child)           # it is running (and outlives the thread that started it)
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=10)
    deadline = time.monotonic() + timeout_s
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not alive(child)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("where", ["main", "thread"])
def test_a_child_ends_when_its_parent_is_killed(where):
    assert kill_parent_then_child_is_gone(PARENT, [where])
