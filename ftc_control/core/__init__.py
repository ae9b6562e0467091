"""ftc_control.core."""
