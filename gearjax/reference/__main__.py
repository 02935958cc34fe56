"""`python -m gearjax.reference bgu|faults [--json] ...`: the reference comparisons' command
line (`gearjax.reference.bgu.main`, `gearjax.reference.faults.main`)."""
import sys

USAGE = ("usage: python -m gearjax.reference {bgu,faults} [--json] [options]\n"
         "  bgu     every reference case gearjax can express (gearjax.reference.bgu)\n"
         "  faults  the five fault cases: faulty GMS and vibration (gearjax.reference.faults)\n"
         "  `python -m gearjax.reference bgu --help`: a comparison's options")


def main(argv=None) -> int:
    """Dispatch to the named comparison's `main`; 0 for --help, 2 without a valid name."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0
    if not argv or argv[0] not in ("bgu", "faults"):
        print(USAGE, file=sys.stderr)
        if argv:
            print(f"error: {argv[0]!r} is not one of: bgu, faults", file=sys.stderr)
        return 2
    from . import bgu, faults

    return (bgu if argv[0] == "bgu" else faults).main(argv[1:])


if __name__ == "__main__":
    sys.exit(main())
