"""The ``vtgrasp`` console script: SIGINT / SIGTERM are routed to
:class:`vtgrasp_cli.interrupts.Interrupted` before anything heavy is imported, so an interrupt
at any moment (the command's imports included) exits 130 / 143 with one line."""

from __future__ import annotations

from vtgrasp_cli import interrupts


def main(argv: list[str] | None = None) -> int:
    """Install the interrupt handlers, then run :func:`vtgrasp_cli.app.main`."""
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
    return run(argv)
