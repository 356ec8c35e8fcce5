"""Command line of the bag package: ``python -m fourwia_bringup.bag info|recover BAG``."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os
import sys

from fourwia_bringup.bag.reader import BagReader
from fourwia_bringup.bag.recovery import recover

DESCRIPTION = 'rosbag2-compatible MCAP bags: writer, reader and recovery of killed recordings.'


def format_info(bag: str) -> str:
    """Return a short human summary of a bag (like ``ros2 bag info``).

    :param bag: a bag directory or .mcap file.
    :return: the text.
    """
    reader = BagReader(bag)
    first, last = reader.time_range_ns()
    lines = [
        f'Files:    {", ".join(os.path.basename(p) for p in reader.files)}',
        f'Duration: {(last - first) / 1e9:.3f} s',
        f'Start:    {first / 1e9:.9f}',
        f'Messages: {reader.message_count}',
        'Topics:',
    ]
    for topic in reader.topics.values():
        lines.append(f'  {topic.name} | {topic.type} | {topic.message_count} msgs')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``info BAG`` and ``recover BAG``.

    :param argv: arguments (default: sys.argv[1:]).
    :return: exit code.
    """
    parser = argparse.ArgumentParser(prog='bag', description=DESCRIPTION)
    sub = parser.add_subparsers(dest='command', required=True)
    p_info = sub.add_parser('info', help='summarize a bag')
    p_info.add_argument('bag')
    p_rec = sub.add_parser('recover', help='rewrite a killed recording whole')
    p_rec.add_argument('bag')
    p_rec.add_argument('--no-keep', action='store_true',
                       help='do not keep the damaged file as <file>.damaged')
    args = parser.parse_args(argv)
    try:
        if args.command == 'info':
            print(format_info(args.bag))
        else:
            result = recover(args.bag, keep_original=not args.no_keep)
            print(f'{result.mcap_path}: {result.messages} messages in {result.chunks} '
                  f'complete chunks recovered; {result.bytes_discarded} bytes discarded '
                  f'({result.stop_reason})')
    except (OSError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    return 0

