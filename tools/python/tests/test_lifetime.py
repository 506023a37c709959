"""Processes started through `lifetime.linked`, and workers that called `die_with_parent`, end
when the process that started them is killed; one started without either outlives its parent
(the orphan a killed benchmark left)."""
import os
import subprocess
import sys
import time
import unittest

STARTER = """
import subprocess, sys, time
sys.path.insert(0, {path!r})
from dgv_sim.lifetime import linked
argv = [sys.executable, "-c", "import time; time.sleep(60)"]
child = subprocess.Popen(linked(argv) if {linked} else argv)
print(child.pid, flush=True)
time.sleep(60)
"""


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] != "Z"


WORKER_STARTER = """
import os, subprocess, sys, time
code = "import sys, time; sys.path.insert(0, sys.argv[1]); from dgv_sim.lifetime import die_with_parent; " \\
       "die_with_parent(int(sys.argv[2])); time.sleep(60)"
child = subprocess.Popen([sys.executable, "-c", code, {path!r}, str(os.getpid())])
print(child.pid, flush=True)
time.sleep(60)
"""
WORKER = object()


def orphan_after_killing_its_parent(linked, starter=None):
    """Starts parent → child, SIGKILLs the parent, returns (child pid, child alive 5 s later)."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # tools/python
    source = WORKER_STARTER.format(path=here) if starter is WORKER else STARTER.format(path=here, linked=linked)
    parent = subprocess.Popen([sys.executable, "-c", source],
                              stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    time.sleep(0.5)  # setpriv sets the flag after its own exec, then execs the command
    parent.kill()
    parent.wait()
    parent.stdout.close()
    deadline = time.monotonic() + 5
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    return child, alive(child)


class LifetimeTest(unittest.TestCase):
    def test_a_worker_that_asked_to_die_with_its_parent_does(self):
        _, survived = orphan_after_killing_its_parent(True, WORKER)
        self.assertFalse(survived)

    def test_a_linked_child_ends_with_its_killed_parent(self):
        _, survived = orphan_after_killing_its_parent(True)
        self.assertFalse(survived)

    def test_an_unlinked_child_outlives_its_killed_parent(self):
        child, survived = orphan_after_killing_its_parent(False)
        try:
            self.assertTrue(survived, "the control case: without the link the child is orphaned")
        finally:
            if survived:
                os.kill(child, 9)


if __name__ == "__main__":
    unittest.main()
