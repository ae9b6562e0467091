"""ftc_control.nodes."""
