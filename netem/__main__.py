"""`python -m netem` runs the same as `teleop netem`."""

from netem.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
