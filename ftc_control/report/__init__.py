"""ftc_control.report."""
