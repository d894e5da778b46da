"""Child processes that end with this one: the Xvfb a run starts, the PX4-semantics peer
`vioquad fly --spawn-peer` starts. The kernel stops them (PR_SET_PDEATHSIG) when their parent
goes, however it goes (an atexit handler does not run on SIGKILL or a crash). Linux only; the
signal fires when the *thread* that started the child ends, so a child that must outlive a
short-lived worker thread is started from a thread that lasts (`from_a_lasting_thread`)."""

import ctypes
import signal
import threading

PR_SET_PDEATHSIG = 1


def die_with_parent():
    """preexec_fn for subprocess.Popen: runs in the child between fork and exec."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def from_a_lasting_thread(start, errors=(RuntimeError,)):
    """start() from the main thread, or else from a daemon thread that lives as long as the
    process; its result is returned, and an exception of `errors` re-raised here."""
    if threading.current_thread() is threading.main_thread():
        return start()
    result, started = {}, threading.Event()

    def parent():
        try:
            result["value"] = start()
        except errors as e:
            result["error"] = e
        started.set()
        threading.Event().wait()

    threading.Thread(target=parent, name="child-parent", daemon=True).start()
    started.wait()
    if "error" in result:
        raise result["error"]
    return result["value"]
