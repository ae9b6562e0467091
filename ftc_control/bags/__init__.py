"""ftc_control.bags."""
