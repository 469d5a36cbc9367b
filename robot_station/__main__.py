"""`python -m robot_station` runs the same as `teleop robot`."""

from robot_station.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
