"""``--coordinator/--num-processes/--process-id``: one sweep spread over several processes.

JAX's multi-process runtime (``jax.distributed.initialize``) must start before JAX makes
its first array (importing granfric makes none, but everything after does); so the command
line reads these flags from the raw argument list and starts the runtime before anything
else runs. This module therefore imports neither granfric nor JAX at import time.
"""

from __future__ import annotations

import argparse

FLAGS = ("--coordinator", "--num-processes", "--process-id")


def add_flags(parser: argparse.ArgumentParser) -> None:
    """The three flags, documented in the subcommand's --help (they are read earlier)."""
    group = parser.add_argument_group(
        "several processes or hosts (jax.distributed; docs/distributed.md)"
    )
    group.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="address of process 0, reachable from every process (e.g. 10.0.0.1:1234)",
    )
    group.add_argument("--num-processes", type=int, help="number of processes in all")
    group.add_argument("--process-id", type=int, help="this process's index, 0 to N-1")


def _pre_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--coordinator")
    parser.add_argument("--num-processes", type=int)
    parser.add_argument("--process-id", type=int)
    return parser


def initialize_from_argv(command: str, argv: list[str]) -> None:
    """Start ``jax.distributed`` if ``argv`` names a coordinator; check the three flags.

    Raises:
        fitting.cli._common.UsageError: a flag is missing, malformed or out of range.
    """
    from ._common import UsageError

    def fail(message):
        raise UsageError(f"granfric {command}: error: {message}")

    if not any(arg.split("=")[0] in FLAGS for arg in argv):
        return
    try:
        args, _ = _pre_parser().parse_known_args(argv)
    except SystemExit:  # a malformed value; the real parser words the message
        return
    if args.coordinator is None or args.num_processes is None or args.process_id is None:
        fail("--coordinator, --num-processes and --process-id go together; give all three")
    host, _, port = args.coordinator.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        fail(f"--coordinator {args.coordinator!r}: expected HOST:PORT, e.g. 127.0.0.1:1234")
    if args.num_processes < 1:
        fail(f"--num-processes = {args.num_processes} must be >= 1")
    if not 0 <= args.process_id < args.num_processes:
        fail(
            f"--process-id = {args.process_id} must be in 0..{args.num_processes - 1} "
            f"(--num-processes = {args.num_processes})"
        )
    if args.num_processes == 1:
        return
    import jax

    try:
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )
    except Exception as exc:  # e.g. JAX already started, coordinator unreachable
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        fail(f"cannot start jax.distributed with --coordinator {args.coordinator}: {reason}")
