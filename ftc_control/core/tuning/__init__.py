"""Gains: `ftc tune` (the paper's conditions), `ftc tune-observer`, Monte Carlo."""
