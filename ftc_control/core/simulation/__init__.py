"""The closed loop offline, scenarios (params files -> checked sets -> core objects), metrics."""
