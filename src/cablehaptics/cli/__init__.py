"""The command-line interface: argument parsing only; all work is done by library functions."""
