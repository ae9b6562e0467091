"""ftc_control.cli."""
