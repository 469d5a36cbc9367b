"""`python -m operator_station` runs the same as `teleop operator`."""

from operator_station.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
