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
    help="Visual-tactile precision grasps (Matak & Hermans, RA-L 2022), simulated in PyBullet "
    "or MuJoCo.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
app.add_typer(robot_cmd.app, name="robot", short_help="Inspect the robot model.")
COMMANDS = (
    ("scene", scene_cmd.scene_command, "Place an object and perceive it once."),
    ("collect", collect_cmd.collect_command, "Collect labelled grasps for training."),
    ("train-autoencoder", train_cmd.train_autoencoder_command, "Pretrain the voxel autoencoder."),
    ("train-classifiers", train_cmd.train_classifiers_command, "Train h_p, h_c, g and g_pos."),
    ("train-sdf", train_sdf_cmd.train_sdf_command, "Train PointSDF on partial views."),
    ("eval-sdf", train_sdf_cmd.eval_sdf_command, "Measure a PointSDF against true meshes."),
    ("plan-preshape", plan_cmd.plan_preshape_command, "Plan a preshape and an arm path."),
    ("plan-contact", plan_cmd.plan_contact_command, "Plan fingertip contacts on SDF^."),
    ("execute", execute_cmd.execute_command, "Close, squeeze and lift in simulation."),
    ("evaluate", evaluate_cmd.evaluate_command, "Run an experiment of the paper."),
    ("demo", demo_cmd.demo_command, "Run the whole pipeline on one object."),
    ("show", show_cmd.show_command, "Draw what a run folder holds."),
    ("compare", compare_cmd.compare_command, "Compare two evaluations scene by scene."),
)
"""Every command: its name, function and one-sentence summary (``vtgrasp --help``)."""
for _name, _function, _summary in COMMANDS:
    app.command(_name, short_help=_summary)(_function)


@app.callback()
def _main(
    verbose: bool = typer.Option(False, "--verbose/--no-verbose", "-v", help="Log at INFO level."),
):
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
            message = " ".join(err.format_message().split()).replace("Value error, ", "")
            typer.echo(f"error: {message}", err=True)
            return err.exit_code
        raise
    # click returns the exit code of what it handled itself (130 for a KeyboardInterrupt)
    if isinstance(returned, int) and not isinstance(returned, bool):
        return returned
    return 0


if __name__ == "__main__":
    sys.exit(main())
