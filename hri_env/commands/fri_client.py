"""Run the FRI client (the PC side): hold the robot, or move one joint out and back.

The client listens on --listen (default 127.0.0.1:30200) and answers each
monitoring message of the controller (or of `hri-env fri-emulator`): it
monitors, echoes the IPO position in COMMANDING_WAIT, and in COMMANDING_ACTIVE
sends the joint positions of the project's SpeedExecutor, stepped at the FRI
sample time, through the command guard. --hold keeps the robot where it is
(the executor at STOP); --move-joint J moves joint J by --amplitude-deg and
back, repeatedly, at the --speed regime of the cell. Any anomaly while
commanding (quality below GOOD, a decode error, a receive timeout, a guard
violation) stops the robot along its path (category 2) and holds it.
It ends when the controller ends the session (IDLE), after --duration seconds,
or on Ctrl-C. With --controller HOST:PORT it accepts datagrams from there only.
Exit status: 0; 1 if the robot was stopped for an anomaly; 2 for bad arguments;
130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import sys
import time

from hri_env.commands.arguments import host_port


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    motion = parser.add_mutually_exclusive_group(required=True)
    motion.add_argument("--hold", action="store_true", help="hold the measured position")
    motion.add_argument("--move-joint", type=int, metavar="J", help="move joint J (1-7)")
    parser.add_argument(
        "--amplitude-deg", type=float, default=10.0, help="joint excursion in degrees"
    )
    parser.add_argument("--speed", choices=("full", "reduced"), default="reduced", help="regime")
    parser.add_argument(
        "--listen",
        "--server",
        dest="listen",
        type=host_port,
        default="127.0.0.1:30200",
        metavar="HOST:PORT",
        help="address the client listens on (default: %(default)s)",
    )
    parser.add_argument(
        "--controller", type=host_port, metavar="HOST:PORT", help="accept only this sender"
    )
    parser.add_argument("--version", choices=("1", "2.5", "2.7"), default="2.7", help="FRI dialect")
    parser.add_argument("--cell", metavar="FILE", help="cell file (speeds and limits)")
    parser.add_argument("--duration", type=float, default=60.0, metavar="S", help="seconds to run")
    parser.add_argument(
        "--realtime", action="store_true", help="run under SCHED_FIFO (root or CAP_SYS_NICE)"
    )
    parser.add_argument(
        "--receive-timeout-ms", type=float, default=100.0, help="longest wait per message"
    )


def run(args: argparse.Namespace) -> int:
    """Run the client for --duration seconds, printing state changes."""
    import math

    from hri_env.cell import load_cell
    from hri_env.config import ConfigError
    from hri_env.hardware.fri import messages_pb2 as pb
    from hri_env.hardware.fri.bench import set_realtime
    from hri_env.hardware.fri.client import FriClient
    from hri_env.hardware.fri.motion import ExecutorMotion, excursion_planner
    from hri_env.robot.command import Regime
    from hri_env.robot.model import RobotModel

    if not 0.0 < args.duration <= 24 * 3600:
        print("error: --duration must be in (0, 86400] seconds", file=sys.stderr)
        return 2
    if not (math.isfinite(args.receive_timeout_ms) and args.receive_timeout_ms > 0.0):
        print("error: --receive-timeout-ms must be > 0", file=sys.stderr)
        return 2
    try:
        cell = load_cell(args.cell)
        model = RobotModel(cell.robot.urdf_path)
        joint = 1 if args.hold else args.move_joint
        planner = excursion_planner(model, cell, joint, math.radians(args.amplitude_deg))
    except (ValueError, ConfigError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    command = Regime.STOP if args.hold else Regime.parse(args.speed)
    motion = ExecutorMotion(planner, command=command)
    try:
        client = FriClient(
            motion,
            model=model,
            version=args.version,
            address=args.listen,
            controller=args.controller,
            receive_timeout_s=args.receive_timeout_ms / 1000.0,
        )
    except OSError as error:
        where = f"{args.listen[0]}:{args.listen[1]}"
        print(f"error: cannot listen on {where}: {error}", file=sys.stderr)
        return 2
    if args.realtime and not set_realtime():
        print("warning: SCHED_FIFO refused; running with default scheduling", file=sys.stderr)
    with client:
        host, port = client.address
        what = "holding" if args.hold else f"moving joint {joint} by {args.amplitude_deg:g} deg"
        print(f"FRI {args.version} client on {host}:{port}, {what}")
        status, last = 0, None
        end = time.monotonic() + args.duration
        try:
            while time.monotonic() < end:
                state = client.step().state
                line = client.describe()
                if line != last and client.session_state is not None:
                    print(f"  {line}", flush=True)
                    last = line
                if state == pb.IDLE:
                    break  # the controller ended the session
        except KeyboardInterrupt:
            status = 130
        stats = client.stats
        print(
            f"received {stats.received}, replies {stats.replies}, timeouts {stats.timeouts}, "
            f"decode errors {stats.decode_errors}, stale {stats.stale}, restarts "
            f"{stats.restarts}, guard violations {stats.guard_violations}"
        )
        if client.anomaly is not None:
            print(f"stopped: {client.anomaly}")
            status = status or 1
    return status
