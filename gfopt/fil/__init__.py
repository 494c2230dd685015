"""Firmware in the loop: the serial protocol, boards (host, qemu, a real port), the harness.

    from gfopt.fil import run_fil, parse_faults
    report = run_fil(layout, board="qemu", scenario="rotating-table", frames=500,
                     faults=parse_faults("drop=0.01,flip=0.01"))
    print("\\n".join(report.lines()))

See ``docs/firmware.md`` for the protocol specification and the harness.
"""

from gfopt.fil.boards import BOARDS, Board, open_board
from gfopt.fil.harness import FilReport, Tolerance, compare, reference_frames, run_fil
from gfopt.fil.inject import Faults, Injector, parse_faults
from gfopt.fil.protocol import PROTOCOL_VERSION, FrameDecoder, encode_frame

__all__ = [
    "BOARDS",
    "Board",
    "Faults",
    "FilReport",
    "FrameDecoder",
    "Injector",
    "PROTOCOL_VERSION",
    "Tolerance",
    "compare",
    "encode_frame",
    "open_board",
    "parse_faults",
    "reference_frames",
    "run_fil",
]
