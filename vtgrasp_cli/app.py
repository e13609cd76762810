"""Typer application: one command per stage. Nothing imports this module but the entry point.

Errors: any :class:`stages.errors.InputError` becomes one line on stderr and exit code 2;
SIGINT / SIGTERM stop the command with one line and exit code 130 / 143
(:mod:`vtgrasp_cli.interrupts`).
"""

from __future__ import annotations

import logging
import sys

import typer

from stages.errors import InputError
from stages.quiet import import_pybullet_quietly
from stages.threads import use_one_thread
from vtgrasp_cli import (
    collect_cmd,
    compare_cmd,
    demo_cmd,
    evaluate_cmd,
    execute_cmd,
    interrupts,
    plan_cmd,
    robot_cmd,
    scene_cmd,
    show_cmd,
    train_cmd,
    train_sdf_cmd,
)

app = typer.Typer(
    name="vtgrasp",
    help="Visual-tactile precision grasps (Matak & Hermans, RA-L 2022) in PyBullet.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
app.add_typer(robot_cmd.app, name="robot")
app.command("scene")(scene_cmd.scene_command)
app.command("collect")(collect_cmd.collect_command)
app.command("train-autoencoder")(train_cmd.train_autoencoder_command)
app.command("train-classifiers")(train_cmd.train_classifiers_command)
app.command("train-sdf")(train_sdf_cmd.train_sdf_command)
app.command("eval-sdf")(train_sdf_cmd.eval_sdf_command)
app.command("plan-preshape")(plan_cmd.plan_preshape_command)
app.command("plan-contact")(plan_cmd.plan_contact_command)
app.command("execute")(execute_cmd.execute_command)
app.command("evaluate")(evaluate_cmd.evaluate_command)
app.command("demo")(demo_cmd.demo_command)
app.command("show")(show_cmd.show_command)
app.command("compare")(compare_cmd.compare_command)


@app.callback()
def _main(verbose: bool = typer.Option(False, "--verbose", "-v", help="Log at INFO level.")):
    # one thread for torch and for the BLAS under numpy and scipy, whatever the environment
    # says: the small batched problems here are 10-100x slower with competing threads (see
    # stages.threads), and results must not depend on a thread count
    use_one_thread()
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the exit code (2 on bad input)."""
    args = sys.argv[1:] if argv is None else list(argv)
    if args and "--help" not in args:  # a command will run (help imports nothing heavy)
        import_pybullet_quietly()
    interrupts.install()
    command = interrupts.command_of(args)
    try:
        returned = app(args=argv, standalone_mode=False)
    except interrupts.Interrupted as err:
        interrupts.leave(err, command)
    except InputError as err:
        typer.echo(f"error: {err}", err=True)
        return 2
    except (PermissionError, IsADirectoryError, NotADirectoryError, FileExistsError) as err:
        # an output the file system refuses (read-only folder, a folder where a file goes, a
        # file where a folder goes): the atomic writes leave nothing half-written
        target = err.filename2 or err.filename  # an atomic write's rename names the target 2nd
        where = f"{target}: " if target else ""
        why = err.strerror or str(err)
        if isinstance(err, FileExistsError):
            why += " (a file where a folder is needed)"
        typer.echo(f"error: {where}{why}", err=True)
        return 2
    except typer.Exit as err:
        return err.exit_code
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 130
    except Exception as err:
        interrupted = interrupts.found_in(err)
        if interrupted is not None:
            interrupts.leave(interrupted, command)
        # usage errors of typer's bundled click: their message on one line, their exit code (2)
        if hasattr(err, "format_message") and isinstance(getattr(err, "exit_code", None), int):
            typer.echo(f"error: {' '.join(err.format_message().split())}", err=True)
            return err.exit_code
        raise
    # click returns the exit code of what it handled itself (130 for a KeyboardInterrupt)
    if isinstance(returned, int) and not isinstance(returned, bool):
        return returned
    return 0


if __name__ == "__main__":
    sys.exit(main())
