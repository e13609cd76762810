"""The ``vtgrasp`` console script: SIGINT / SIGTERM are routed to
:class:`vtgrasp_cli.interrupts.Interrupted` before anything heavy is imported, so an interrupt
at any moment (the command's imports included) exits 130 / 143 with one line."""

from __future__ import annotations

from vtgrasp_cli import interrupts


def main(argv: list[str] | None = None) -> int:
    """Install the interrupt handlers, then run :func:`vtgrasp_cli.app.main`; on the process's
    own command line (``argv`` None), end the process with its exit code (:func:`exit_now`)."""
    import sys

    interrupts.install()
    args = sys.argv[1:] if argv is None else list(argv)
    command = interrupts.command_of(args)
    try:
        from vtgrasp_cli.app import main as run
    except interrupts.Interrupted as err:
        interrupts.leave(err, command)
    except Exception as err:  # an extension's initialisation cut short by the interrupt
        interrupted = interrupts.found_in(err)
        if interrupted is None:
            raise
        interrupts.leave(interrupted, command)
    code = run(argv)
    if argv is None:  # the process's own command line: it ends here
        exit_now(code)
    return code


def exit_now(code: int) -> None:
    """End the process with ``code`` after the ``atexit`` handlers (multiprocessing's
    finalisers, logging's flush) and a flush of stdout / stderr, without the interpreter's
    teardown (module clean-up and the C++ static destructors of torch and the other
    extensions: about 0.6-1.0 s of every stage's exit on a 2-core machine). Returns, for the
    normal exit, while another thread is alive (the normal exit joins it)."""
    import atexit
    import os
    import sys
    import threading

    if threading.active_count() > 1:
        return
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to say
            pass
    os._exit(code)
